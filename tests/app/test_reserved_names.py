"""Names that could collide: the ``api:`` prefix is reserved for the accounts of API
keys, and an API key name must leave room for it (real HTTP, SQLite and PostgreSQL)."""

from __future__ import annotations

import secrets
from typing import Any

from sqlalchemy import select

from tests.conftest import ADMIN_PASSWORD, LiveServer, csrf_from


def _post(c: Any, path: str, data: dict[str, str]) -> Any:
    token = csrf_from(c.get(path).text)
    return c.post(path, data={**data, "csrf_token": token})


def _users(live_server: LiveServer) -> dict[str, Any]:
    from app.core.db import Database
    from app.models import User

    db = Database(live_server.database_url)
    try:
        with db.session() as s:
            return {u.username: (u.is_service, u.role) for u in s.scalars(select(User))}
    finally:
        db.dispose()


def test_person_account_with_api_prefix_is_refused(live_server: LiveServer) -> None:
    tag = secrets.token_hex(3)
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        for name in (f"api:zed{tag}", f"API:zed{tag}", f" api:zed{tag}"):
            r = _post(adm, "/admin/users", {"username": name, "role": "clinician"})
            assert r.status_code == 422, r.text[:300]
            assert "must not begin with &#39;api:&#39;" in r.text
        # the key named zed… then gets its own service account, not a person's
        r = _post(adm, "/admin/api-keys", {"name": f"zed{tag}", "role": "admin"})
        assert r.status_code == 200, r.text[:300]
    users = _users(live_server)
    assert users[f"api:zed{tag}"] == (True, "admin")
    assert f"API:zed{tag}" not in users


def test_key_named_like_an_old_person_account_is_refused(live_server: LiveServer) -> None:
    # a person account made before the prefix was reserved is never taken over
    from app.core.db import Database
    from app.models import User

    tag = secrets.token_hex(3)
    db = Database(live_server.database_url)
    with db.session() as s:
        s.add(User(username=f"api:old{tag}", role="researcher", password_hash=None))
        s.commit()
    db.dispose()
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        r = _post(adm, "/admin/api-keys", {"name": f"old{tag}", "role": "admin"})
        assert r.status_code == 409 and "is a person&#39;s account" in r.text
    assert _users(live_server)[f"api:old{tag}"] == (False, "researcher")


def test_api_key_name_leaves_room_for_the_prefix(live_server: LiveServer) -> None:
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        for n in (61, 64, 65, 200):
            name = ("k" + secrets.token_hex(40))[:n]
            r = _post(adm, "/admin/api-keys", {"name": name, "role": "clinician"})
            assert r.status_code == 422, (n, r.text[:300])
            assert "name must be 1 to 60 characters" in r.text
            assert name[:60] not in adm.get("/admin/api-keys").text
        name = ("k" + secrets.token_hex(40))[:60]
        r = _post(adm, "/admin/api-keys", {"name": name, "role": "clinician"})
        assert r.status_code == 200, r.text[:300]
    assert _users(live_server)[f"api:{name}"] == (True, "clinician")
    # a person's name of 65 characters is refused too, not cut to 64 and stored
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        long = "u" * 65
        r = _post(adm, "/admin/users", {"username": long, "role": "clinician"})
        assert r.status_code == 422
    assert not any(u.startswith("u" * 64) for u in _users(live_server))
