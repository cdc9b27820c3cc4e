"""Idempotency across a crash (issue 23 item 5), SQLite and PostgreSQL: the server is
killed with SIGKILL right after the transaction that stores an analysis commits, before
any byte of the response is sent; after a restart the resend with the same
``Idempotency-Key`` gets the first response (replayed) and no second analysis exists."""

from __future__ import annotations

import secrets
import signal
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import HIP_A, LiveServer, make_database_url


@pytest.fixture()
def crashing(backend: str, tmp_path: Path) -> Iterator[LiveServer]:
    url, schema = make_database_url(backend, tmp_path)
    srv = LiveServer(database_url=url, data_dir=tmp_path)
    try:
        srv.seed()
        srv.start(timeout=180)
        yield srv
    finally:
        srv.stop()
        if schema is not None:
            schema.drop()


def _analyses(server: LiveServer, pid: int) -> int:
    with server.api("admin") as c:
        return int(c.get(f"/api/v1/patients/{pid}/analyses").json()["total"])


def test_sigkill_between_commit_and_response(crashing: LiveServer) -> None:
    srv = crashing
    with srv.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": "CRASH-1"}).json()["id"]
    path = f"/api/v1/patients/{pid}/analyses"
    key = f"crash-{secrets.token_hex(8)}"
    # the same server, now killing itself right after committing a POST to `path`
    srv.stop()
    srv.extra_env["HIPSTRESS_TEST_SIGKILL_AFTER_COMMIT"] = path
    srv.start(timeout=180)
    with srv.api() as c:
        with pytest.raises(httpx.HTTPError):  # no response: the process is gone
            c.post(path, json=HIP_A, headers={"Idempotency-Key": key})
    assert srv.process is not None
    assert srv.process.wait(30) == -signal.SIGKILL
    del srv.extra_env["HIPSTRESS_TEST_SIGKILL_AFTER_COMMIT"]
    srv.start(timeout=180)
    assert _analyses(srv, pid) == 1  # the write was committed before the kill
    with srv.api() as c:
        again = c.post(path, json=HIP_A, headers={"Idempotency-Key": key})
        assert again.status_code == 201, again.text
        assert again.headers["idempotent-replayed"] == "true"
        first_id = again.json()["id"]
        # the replay is the stored first response: the analysis that exists
        assert c.get(f"/api/v1/analyses/{first_id}").json()["id"] == first_id
        assert c.post(path, json=HIP_A, headers={"Idempotency-Key": key}
                      ).json() == again.json()
    assert _analyses(srv, pid) == 1

