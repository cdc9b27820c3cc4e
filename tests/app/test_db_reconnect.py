"""PostgreSQL without a pre-ping per checkout: a server whose database connections were
all terminated (as by a PostgreSQL restart) answers the next requests normally."""

from __future__ import annotations

import secrets
from pathlib import Path

import pytest

from tests.conftest import HIP_A, PG_ADMIN_URL, LiveServer, make_database_url

pytestmark = pytest.mark.postgres


def _terminate(application_name: str) -> int:
    """Terminate every backend of ``application_name``, waiting until each is gone."""
    import psycopg

    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        rows = conn.execute(
            "SELECT pg_terminate_backend(pid, 5000) FROM pg_stat_activity "
            "WHERE application_name = %s", (application_name,)).fetchall()
    return sum(1 for (ok,) in rows if ok)


def test_requests_after_backends_are_terminated(tmp_path: Path) -> None:
    url, schema = make_database_url("postgres", tmp_path)
    assert schema is not None
    name = f"hs_reconnect_{secrets.token_hex(4)}"
    server = LiveServer(database_url=f"{url}&application_name={name}", data_dir=tmp_path)
    try:
        server.seed()
        server.start()
        with server.api() as api:
            pid = api.post("/api/v1/patients", json={"identifier": "RC-1"}).json()["id"]
            for _ in range(3):
                assert api.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A
                                ).status_code == 201
            for round_ in range(2):  # twice: the replacement connections too
                assert _terminate(name) >= 1, "the server held no connection"
                for _ in range(3):
                    r = api.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A)
                    assert r.status_code == 201, (round_, r.status_code, r.text)
                r = api.get(f"/api/v1/patients/{pid}/analyses")
                assert r.status_code == 200 and r.json()["total"] == 3 * (round_ + 2)
    finally:
        server.stop()
        schema.drop()
