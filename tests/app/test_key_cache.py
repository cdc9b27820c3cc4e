"""The API key cache (app/services/key_cache.py): a revoked key is refused at once by the
server process that revoked it, and within ``HIPSTRESS_API_KEY_CACHE_S`` by another
server process on the same database.

Two real servers share one database: ``fast`` keeps keys for 1 s, ``slow`` for a minute
(the longest allowed), so when ``slow`` refuses a key it had cached, only the
invalidation at the revocation can explain it, and when ``fast`` refuses it, the expiry
did (it was not told).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from sqlalchemy import select

from tests.conftest import ADMIN_PASSWORD, LiveServer, csrf_from, make_database_url

FAST_TTL_S = 1.0


@contextmanager
def _two_servers(backend: str, tmp: Path) -> Iterator[tuple[LiveServer, LiveServer]]:
    url, schema = make_database_url(backend, tmp)
    (tmp / "fast").mkdir()
    (tmp / "slow").mkdir()
    fast = LiveServer(database_url=url, data_dir=tmp / "fast",
                      extra_env={"HIPSTRESS_API_KEY_CACHE_S": str(FAST_TTL_S)})
    slow = LiveServer(database_url=url, data_dir=tmp / "slow",
                      extra_env={"HIPSTRESS_API_KEY_CACHE_S": "60"})
    try:
        fast.seed()
        slow.keys = fast.keys
        fast.start()
        slow.start()
        yield fast, slow
    finally:
        fast.stop()
        slow.stop()
        if schema is not None:
            schema.drop()


def _key_id(server: LiveServer, name: str) -> int:
    from app.core.db import Database
    from app.models import ApiKey

    db = Database(server.database_url)
    try:
        with db.session() as s:
            return int(s.scalar(select(ApiKey.id).where(ApiKey.name == name)))
    finally:
        db.dispose()


def _revoke_through(server: LiveServer, key_id: int) -> None:
    with server.browser_client("admin", ADMIN_PASSWORD) as adm:
        token = csrf_from(adm.get("/admin/api-keys").text)
        r = adm.post(f"/admin/api-keys/{key_id}/revoke", data={"csrf_token": token})
        assert r.status_code == 303, r.text


def _status(server: LiveServer, key: str) -> int:
    return httpx.get(server.url + "/api/v1/analyses", headers={"X-API-Key": key},
                     timeout=30).status_code


def test_revocation_bounds(backend: str, tmp_path: Path) -> None:
    with _two_servers(backend, tmp_path) as (fast, slow):
        key = fast.keys["clinician"]
        other = fast.keys["admin"]
        for server in (fast, slow):  # cached in both processes now
            assert _status(server, key) == 200
            assert _status(server, key) == 200
            assert _status(server, other) == 200

        _revoke_through(slow, _key_id(slow, "test-clinician"))

        # the revoking process: at once, although its entry had a minute to live
        assert _status(slow, key) == 401
        with httpx.Client(base_url=slow.url,
                          headers={"Authorization": f"Bearer {key}"}) as api:
            assert api.get("/api/v1/analyses").status_code == 401
        # another process: once its bound has passed (nobody told it)
        time.sleep(FAST_TTL_S + 0.5)
        assert _status(fast, key) == 401
        # the other keys are not affected, in either process
        assert _status(slow, other) == 200
        assert _status(fast, other) == 200


def test_cache_keeps_recording_last_use(tmp_path: Path) -> None:
    """Cached requests still record when the key was last used (to its resolution)."""
    with _two_servers("sqlite", tmp_path) as (fast, _slow):
        key = fast.keys["researcher"]
        assert _status(fast, key) == 200
        from app.core.db import Database
        from app.models import ApiKey

        db = Database(fast.database_url)
        try:
            with db.session() as s:
                row = s.scalar(select(ApiKey).where(ApiKey.name == "test-researcher"))
                assert row is not None and row.last_used_at is not None
        finally:
            db.dispose()


@pytest.mark.parametrize("ttl", ["-1", "61", "soon"])
def test_cache_setting_is_checked(ttl: str, tmp_path: Path) -> None:
    from pydantic import ValidationError

    from app.core.config import Settings

    with pytest.raises(ValidationError, match="api_key_cache_s"):
        Settings(api_key_cache_s=ttl, data_dir=tmp_path)  # type: ignore[arg-type]
