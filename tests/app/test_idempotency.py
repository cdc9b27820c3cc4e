"""Idempotency-Key on API POSTs over real HTTP (SQLite and PostgreSQL): a resend returns
the first response and creates nothing; another body with the key is 422; a key still
being processed is 409; keys are per user; requests without the header are unchanged."""

from __future__ import annotations

import json
import secrets
from datetime import timedelta

from sqlalchemy import select

from app.core.db import Database
from app.core.idempotency import request_digest
from app.models import IdempotencyKey, User, utcnow
from tests.conftest import HIP_A, LiveServer


def _key() -> str:
    return f"idem-{secrets.token_hex(8)}"


def _total(server: LiveServer) -> tuple[int, int]:
    with server.api("admin") as c:
        return (c.get("/api/v1/patients", params={"limit": 1}).json()["total"],
                c.get("/api/v1/analyses", params={"limit": 1}).json()["total"])


def test_resend_returns_first_response_and_creates_nothing(live_server: LiveServer) -> None:
    key = _key()
    body = {"identifier": f"IDEM-{secrets.token_hex(4)}"}
    with live_server.api() as c:
        first = c.post("/api/v1/patients", json=body, headers={"Idempotency-Key": key})
        assert first.status_code == 201
        before = _total(live_server)
        again = c.post("/api/v1/patients", json=body, headers={"Idempotency-Key": key})
        assert again.status_code == 201
        assert again.json() == first.json()
        assert again.headers["idempotent-replayed"] == "true"
        assert "idempotent-replayed" not in first.headers
        assert _total(live_server) == before
        # An analysis resent: the same id, one analysis.
        pid = first.json()["id"]
        k2 = _key()
        a1 = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A,
                    headers={"Idempotency-Key": k2})
        a2 = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A,
                    headers={"Idempotency-Key": k2})
        assert a1.status_code == a2.status_code == 201
        assert a1.json()["id"] == a2.json()["id"]
        listed = c.get(f"/api/v1/patients/{pid}/analyses").json()
        assert listed["total"] == 1
        # Without the header the same request does run again (here: a duplicate MRN).
        assert c.post("/api/v1/patients", json=body).status_code == 409


def test_errors_are_replayed_too(live_server: LiveServer) -> None:
    key = _key()
    with live_server.api() as c:
        bad = {**HIP_A, "r_mm": 900.0}
        r1 = c.post("/api/v1/analyses", json=bad, headers={"Idempotency-Key": key})
        r2 = c.post("/api/v1/analyses", json=bad, headers={"Idempotency-Key": key})
        assert r1.status_code == r2.status_code == 422
        assert r1.json() == r2.json()


def test_same_key_other_body_is_422(live_server: LiveServer) -> None:
    key = _key()
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=HIP_A, headers={"Idempotency-Key": key})
        assert r.status_code == 200
        before = _total(live_server)
        r = c.post("/api/v1/analyses", json=HIP_A, headers={"Idempotency-Key": key})
        assert r.status_code == 422
        assert "different request" in r.json()["detail"]
        r = c.post("/api/v1/compute", json={**HIP_A, "ce_deg": 20.0},
                   headers={"Idempotency-Key": key})
        assert r.status_code == 422
        assert _total(live_server) == before


def test_keys_are_per_user(live_server: LiveServer) -> None:
    key = _key()
    with live_server.api("clinician") as c:
        a = c.post("/api/v1/analyses", json=HIP_A, headers={"Idempotency-Key": key})
    with live_server.api("researcher") as c:
        b = c.post("/api/v1/analyses", json=HIP_A, headers={"Idempotency-Key": key})
    assert a.status_code == b.status_code == 201
    assert a.json()["id"] != b.json()["id"]


def _user_id(server: LiveServer, username: str) -> int:
    from sqlalchemy import select

    db = Database(server.database_url)
    try:
        with db.session() as s:
            uid = s.scalar(select(User.id).where(User.username == username))
            assert uid is not None
            return int(uid)
    finally:
        db.dispose()


def _insert_processing(server: LiveServer, key: str, body: bytes, age: timedelta) -> None:
    """The key recorded as "processing" for this request of the clinician's API key, as
    by a simultaneous request (or by a process that died ``age`` ago)."""
    db = Database(server.database_url)
    try:
        with db.session() as s:
            uid = s.scalar(select(User.id).where(User.username == "api:test-clinician"))
            assert uid is not None
            now = utcnow() - age
            s.add(IdempotencyKey(
                user_id=uid, key=key, created_at=now, expires_at=now + timedelta(hours=24),
                request_hash=request_digest("POST", "/api/v1/analyses", b"", body)))
            s.commit()
    finally:
        db.dispose()


def test_concurrent_resend_is_409_until_the_first_finishes(live_server: LiveServer) -> None:
    body = json.dumps(HIP_A).encode()
    busy = _key()
    _insert_processing(live_server, busy, body, timedelta(0))
    before = _total(live_server)
    headers = {"Idempotency-Key": busy, "Content-Type": "application/json"}
    with live_server.api() as c:
        r = c.post("/api/v1/analyses", content=body, headers=headers)
        assert r.status_code == 409 and r.headers["retry-after"] == "1"
        assert "still being processed" in r.json()["detail"]
        assert _total(live_server) == before
        # A record left by a process that died is taken over after STALE (5 min).
        stale = _key()
        _insert_processing(live_server, stale, body, timedelta(minutes=10))
        r = c.post("/api/v1/analyses", content=body,
                   headers={**headers, "Idempotency-Key": stale})
        assert r.status_code == 201
        r2 = c.post("/api/v1/analyses", content=body,
                    headers={**headers, "Idempotency-Key": stale})
        assert r2.status_code == 201 and r2.json()["id"] == r.json()["id"]


def test_bad_key_and_unauthenticated(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=HIP_A, headers={"Idempotency-Key": "x" * 256})
        assert r.status_code == 422 and "Idempotency-Key" in r.json()["detail"]
    import httpx

    r = httpx.post(live_server.url + "/api/v1/compute", json=HIP_A,
                   headers={"Idempotency-Key": _key()})
    assert r.status_code == 401


def test_header_is_in_the_openapi_document(live_server: LiveServer) -> None:
    import re

    import httpx

    doc = httpx.get(live_server.url + "/openapi.json").json()
    posts = {p: i["post"] for p, i in doc["paths"].items()
             if p.startswith("/api/") and "post" in i}
    assert "/api/v1/compute" in posts and "/api/v1/fhir" in posts
    for path, op in posts.items():
        (param,) = [p for p in op["parameters"] if p["name"] == "Idempotency-Key"]
        assert param["in"] == "header" and param["required"] is False, path
        pattern = re.compile(param["schema"]["pattern"])
        # the documented pattern accepts what the middleware accepts, and nothing more
        assert pattern.match(_key()) and pattern.match("!" * 255)
        assert not pattern.match("x" * 256) and not pattern.match("a b")
        assert "Idempotency-Key" in op["responses"]["409"]["description"], path
    assert posts["/api/v1/compute"]["responses"]["409"]["content"]["application/json"][
        "schema"] == {"$ref": "#/components/schemas/ErrorResponse"}
    assert "ErrorResponse" in doc["components"]["schemas"]
