"""Data survive a restart of the server on the same SQLite file."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import HIP_A, LiveServer


@pytest.fixture
def own_server(tmp_path: Path) -> Iterator[LiveServer]:
    server = LiveServer(database_url=f"sqlite:///{tmp_path / 'var' / 'hipstress.db'}",
                        data_dir=tmp_path)
    server.seed()
    server.start()
    try:
        yield server
    finally:
        server.stop()


def test_restart_keeps_patients_analyses_and_sessions(own_server: LiveServer) -> None:
    with own_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": "KEEP-1", "name": "Ivo"}).json()["id"]
        a = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()
    with own_server.browser_client() as web:
        assert web.get(f"/analyses/{a['id']}").status_code == 200
        own_server.restart()
        # the cookie session and the API key still work; the records are all there
        assert web.get(f"/analyses/{a['id']}").status_code == 200
    with own_server.api() as c:
        again = c.get(f"/api/v1/analyses/{a['id']}").json()
        assert again == a
        assert c.get("/api/v1/patients", params={"query": "KEEP-1"}).json()["total"] == 1
    assert (own_server.data_dir / "var" / "hipstress.db").exists()
