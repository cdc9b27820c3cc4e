"""Stored poison (issue 23 item 3), over real HTTP on SQLite and PostgreSQL: an archive
file whose results, ``created_by`` or ``model_version`` hold a lone surrogate, NUL or a
control character is refused (422) and stores nothing — with an ``Idempotency-Key`` the
resend is the same refusal, still nothing stored; the flush guard refuses such a row
from any code path; ``hipstress check`` finds rows poisoned before the rules held and
``--repair`` makes them readable again."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select, update

from app.core.db import Database
from app.core.stored_text import StoredTextRefused
from app.models import Analysis, User
from app.services.archive import FORMAT_ANALYSIS
from tests.conftest import HIP_A, HIPSTRESS, LiveServer, running_server


def _file(**over: Any) -> dict[str, Any]:
    return {"format": FORMAT_ANALYSIS, "model_version": "1.1.0", "created_by": "ana",
            "inputs": HIP_A, "results": {"model_version": "1.1.0", "note": "ok"}, **over}


def _total(server: LiveServer) -> int:
    with server.api("admin") as c:
        return int(c.get("/api/v1/analyses", params={"limit": 1}).json()["total"])


POISON: list[tuple[str, list[Any]]] = [
    # (raw JSON of the file with a poisoned value, the location the 422 names)
    (json.dumps(_file(results={"a": {"b": ["x", "\ud800"]}})), ["results", "a", "b", 1]),
    (json.dumps(_file(results={"\udfff": 1})), ["results", "<key>"]),
    (json.dumps(_file(results={"note": "a\u0000b"})), ["results", "note"]),
    (json.dumps(_file(results={"note": "a\u001bb"})), ["results", "note"]),
    (json.dumps(_file(created_by="x\u0000y")), ["created_by"]),
    (json.dumps(_file(model_version="1.1.0\ud800")), ["model_version"]),
    (json.dumps(_file(model_version="1\u0007")), ["model_version"]),
]


def test_poisoned_imports_are_refused_and_store_nothing(live_server: LiveServer) -> None:
    assert "\\ud800" in POISON[0][0]  # the surrogate travels as JSON's escape
    before = _total(live_server)
    with live_server.api() as c:
        for i, (raw, field) in enumerate(POISON):
            r = c.post("/api/v1/analyses/import", content=raw,
                       headers={"Content-Type": "application/json"})
            assert r.status_code == 422, (field, r.status_code, r.text)
            assert r.json()["detail"][0]["loc"] == ["body", *field], r.text
            key = {"Idempotency-Key": f"poison-{i}-{live_server.port}"}
            first = c.post("/api/v1/analyses/import", content=raw,
                           headers={"Content-Type": "application/json", **key})
            again = c.post("/api/v1/analyses/import", content=raw,
                           headers={"Content-Type": "application/json", **key})
            assert first.status_code == again.status_code == 422
            assert again.headers.get("idempotent-replayed") == "true"
        ok = c.post("/api/v1/analyses/import", json=_file())
        assert ok.status_code == 201, ok.text
        assert c.get(f"/api/v1/analyses/{ok.json()['id']}").status_code == 200
    assert _total(live_server) == before + 1


def test_the_flush_guard_refuses_poison_from_any_path(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'g.db'}")
    with db.session() as s:
        s.add(User(username="x\ud800", role="clinician"))
        with pytest.raises(StoredTextRefused, match="username"):
            s.flush()
        s.rollback()
        assert s.scalar(select(User.id)) is None
    db.dispose()


def _poison_rows(server: LiveServer) -> tuple[int, int]:
    """Two real analyses, then poisoned past the guard (Core updates), as an older
    version stored them."""
    with server.api() as c:
        ids = [int(c.post("/api/v1/analyses/import", json=_file()).json()["id"]),
               int(c.post("/api/v1/analyses", json=HIP_A).json()["id"])]
    db = Database(server.database_url)
    with db.session() as s:
        prov = dict(s.scalar(select(Analysis.provenance).where(Analysis.id == ids[0])) or {})
        assert prov["original_created_by"] == "ana"
        prov["original_created_by"] = "ana\ud800"
        s.execute(update(Analysis).where(Analysis.id == ids[0]).values(provenance=prov))
        s.execute(update(Analysis).where(Analysis.id == ids[1])
                  .values(model_version="1.1.0\x07"))
        s.commit()
    db.dispose()
    return ids[0], ids[1]


def _check(server: LiveServer, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([HIPSTRESS, "check", *args], env=server.env(), text=True,
                          capture_output=True, timeout=120, cwd=server.data_dir)


def test_check_finds_and_repairs_poisoned_rows(backend: str, tmp_path: Path) -> None:
    with running_server(backend, tmp_path) as server:
        bad, ctrl = _poison_rows(server)
        with server.api() as c:
            assert c.get(f"/api/v1/analyses/{bad}").status_code == 500  # the poison
        report = _check(server, "--json")
        assert report.returncode == 1, report.stderr
        found = {(f["table"], f["id"], f["column"]) for f in json.loads(report.stdout)}
        assert found == {("analyses", bad, "provenance"), ("analyses", ctrl, "model_version")}
        fixed = _check(server, "--repair")
        assert fixed.returncode == 0, fixed.stdout + fixed.stderr
        assert "2 value(s) breaking the text rules, 0 left" in fixed.stdout
        assert _check(server).returncode == 0
        with server.api() as c:
            r = c.get(f"/api/v1/analyses/{bad}")
            assert r.status_code == 200, r.text
            assert r.json()["provenance"]["original_created_by"] == "ana\ufffd"
            assert c.get(f"/api/v1/analyses/{ctrl}").json()["model_version"] == "1.1.0"
