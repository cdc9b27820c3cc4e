"""Complete, append-only audit trail (issue 12 part 5): list reads with their record
counts, the viewer's scene, the report and exports are audited; UPDATE and DELETE of
``audit_events`` are refused by the database; no code path updates or deletes them."""

from __future__ import annotations

import csv
import io
import re
import secrets
from pathlib import Path

import pytest
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError

from app.core.db import Database
from app.services import audit
from tests.conftest import ADMIN_PASSWORD, BACKENDS, HIP_A, ROOT, LiveServer, make_database_url


def _events(live_server: LiveServer) -> list[dict[str, str]]:
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        body = adm.get("/admin/audit.csv").text
    return list(csv.DictReader(io.StringIO(body)))


def test_list_reads_scenes_and_exports_are_audited(live_server: LiveServer) -> None:
    mrn = f"AUD-{secrets.token_hex(4)}"
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn, "name": "Ana"}).json()["id"]
        aid = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
        n_patients = len(c.get("/api/v1/patients", params={"query": mrn}).json()["items"])
        c.get(f"/api/v1/patients/{pid}/analyses").raise_for_status()
        c.get("/api/v1/analyses", params={"limit": 3}).raise_for_status()
    with live_server.browser_client() as web:
        for path in ("/patients", "/analyses", f"/patients/{pid}",
                     f"/viewer/analyses/{aid}/scene.viser", f"/analyses/{aid}/export.csv",
                     f"/analyses/{aid}/export.json", f"/analyses/{aid}/report.pdf"):
            assert web.get(path).status_code == 200, path
    ev = _events(live_server)

    def has(action: str, channel: str, **kw: str) -> dict[str, str]:
        for e in ev:
            if e["action"] == action and e["channel"] == channel and all(
                    e[k] == v for k, v in kw.items()):
                return e
        raise AssertionError(f"no {action} {channel} {kw}")

    assert has("patient.list", "api")["record_count"] == str(n_patients) == "1"
    assert has("analysis.list", "api", entity="patient", entity_id=str(pid))["record_count"] \
        == "1"
    assert int(has("analysis.list", "api", entity="")["record_count"]) <= 3
    assert has("patient.list", "web")["record_count"] != ""
    assert has("analysis.list", "web", entity="")["record_count"] != ""
    has("analysis.list", "web", entity="patient", entity_id=str(pid))
    for action in ("analysis.view_3d", "analysis.export_csv", "analysis.export_json",
                   "analysis.report_pdf"):
        has(action, "web", entity="analysis", entity_id=str(aid))


@pytest.mark.parametrize("backend", BACKENDS)
def test_audit_events_are_append_only_in_the_database(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    db = Database(url)
    try:
        with db.session() as s:
            audit.record(s, user=None, action="test.event")
            s.commit()
        for stmt in ("UPDATE audit_events SET action = 'forged'",
                     "DELETE FROM audit_events"):
            with db.engine.connect() as conn:
                with pytest.raises(DBAPIError, match="append-only"):
                    conn.execute(text(stmt))
                conn.rollback()
        with db.engine.connect() as conn:
            assert conn.execute(text("SELECT action FROM audit_events")).scalars().all() \
                == ["test.event"]
    finally:
        db.dispose()
        if schema is not None:
            schema.drop()


def test_no_code_updates_or_deletes_audit_events() -> None:
    pattern = re.compile(r"(update|delete)\(\s*(AuditEvent|_TABLE)\b|"
                         r"(UPDATE|DELETE FROM)\s+audit_events", re.I)
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "app").rglob("*.py")
                 if "migrations" not in p.parts and pattern.search(p.read_text())]
    assert offenders == []
