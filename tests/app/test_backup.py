"""``hipstress backup`` while the server runs, ``hipstress restore`` into a fresh, empty
database: the same patients, analyses, corrections, audit events, users and API keys
(SQLite file copy; PostgreSQL with pg_dump and with the JSON dump)."""

from __future__ import annotations

import secrets
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from tests.conftest import (
    HIP_A,
    HIPSTRESS,
    PG_ADMIN_URL,
    LiveServer,
    make_database_url,
    need_postgres,
)

TABLES = ["users", "api_keys", "patients", "analyses", "analysis_corrections",
          "audit_events"]


def _snapshot(url: str) -> dict[str, list[Any]]:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return {t: [tuple(r) for r in conn.execute(text(f"SELECT * FROM {t} ORDER BY 1"))]
                    for t in TABLES}
    finally:
        engine.dispose()


def _cli(server: LiveServer, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([HIPSTRESS, *args], env=server.env(), cwd=server.data_dir,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def server(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LiveServer]:
    url, schema = make_database_url(str(request.param), tmp_path)
    s = LiveServer(database_url=url, data_dir=tmp_path)
    try:
        s.seed()
        s.start(timeout=180)
        with s.api() as c:
            p = c.post("/api/v1/patients", json={"identifier": "BACKUP-1", "name": "Žiga",
                                                 "notes": "line 1\nline 2"}).json()
            old = c.post(f"/api/v1/patients/{p['id']}/analyses", json=HIP_A).json()
            c.post(f"/api/v1/patients/{p['id']}/analyses",
                   json={**HIP_A, "ce_deg": 30.0, "previous_id": old["id"]}).raise_for_status()
            c.post("/api/v1/analyses", json=HIP_A).raise_for_status()
        yield s
    finally:
        s.stop()
        if schema is not None:
            schema.drop()


def _fresh_target(server: LiveServer, tmp: Path, fmt: str) -> tuple[str, Any]:
    if server.database_url.startswith("sqlite"):
        return f"sqlite:///{tmp / 'restored.db'}", None
    need_postgres()
    import psycopg

    if fmt == "json":
        from tests.conftest import new_pg_schema

        schema = new_pg_schema()
        return schema.url, schema.drop
    # pg_dump keeps the schema's name: restore into a new database
    name = f"hs_restore_{secrets.token_hex(5)}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    base, _, query = server.database_url.partition("?")
    return f"{base.rsplit('/', 1)[0]}/{name}?{query}", drop


@pytest.mark.parametrize("fmt", ["auto", "json"])
def test_backup_while_running_and_restore(server: LiveServer, tmp_path: Path,
                                          fmt: str) -> None:
    if fmt == "json" and server.database_url.startswith("sqlite"):
        pytest.skip("SQLite's backup is the database file")  # the JSON path: PostgreSQL
    before = _snapshot(server.database_url)
    assert len(before["patients"]) == 1 and len(before["analyses"]) == 3
    assert before["analysis_corrections"] and before["audit_events"]
    file = tmp_path / f"backup.{fmt}"
    r = _cli(server, "backup", str(file), "--format", fmt)
    assert r.returncode == 0, r.stderr
    assert file.stat().st_mode & 0o777 == 0o600  # patients' records and password hashes
    with server.api() as c:  # the server kept running and still answers
        assert c.get("/api/v1/patients").json()["total"] == 1
    target, drop = _fresh_target(server, tmp_path / "restore", fmt)
    (tmp_path / "restore").mkdir(exist_ok=True)
    try:
        r = _cli(server, "restore", str(file), "--database-url", target)
        assert r.returncode == 0, r.stderr
        after = _snapshot(target)
        assert after == before
        again = _cli(server, "restore", str(file), "--database-url", target)
        assert again.returncode == 2 and "not empty" in again.stderr
        # the restored database works: a server on it reads the records and adds new ones
        restored = LiveServer(database_url=target, data_dir=tmp_path / "restore")
        restored.keys = dict(server.keys)
        restored.start(timeout=180)
        try:
            with restored.api() as c:
                assert c.get("/api/v1/patients").json()["items"][0]["identifier"] == \
                    "BACKUP-1"
                assert c.post("/api/v1/patients", json={"identifier": "AFTER-1"}
                              ).status_code == 201
        finally:
            restored.stop()
    finally:
        if drop is not None:
            drop()
