"""Hostile input against every operation of the OpenAPI document, over real HTTP on
SQLite and PostgreSQL: NaN, ±Infinity, 1e309, NUL, lone surrogates, huge ids and wrong
types give a 4xx (never a 5xx), the same keep-alive connection then answers the next
request, and no patient value sent reaches the server log.

Also: text fields of the web forms, the request body limit (413 without reading the body),
``Allow`` on 405 and the keep-alive guard after an unexpected error.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any
from urllib.parse import quote

import httpx
import pytest

from tests.conftest import HIP_A, LiveServer, csrf_from

#: Recognisable patient values: none may appear in the server log.
MARK = "ZEBRAQUOKKA"
_RAW_1E309 = "__raw_1e309__"

#: Values of a JSON body field (each replaces one field, then all fields at once).
HOSTILE_VALUES: list[Any] = [
    float("nan"), float("inf"), float("-inf"), _RAW_1E309, f"{MARK}\x00mrn",
    f"{MARK}\ud800mrn", f"{MARK}\udfffname", 2**64, -(2**63) - 1, True, [MARK], {MARK: 1},
    None, "", 10**400, -(10**400),  # no float holds an integer of 400 digits
]
#: Values of a path id (all must be 404 or 422).
HOSTILE_IDS = ["2147483648", "9223372036854775808", "99999999999999999999999999", "0",
               "-1", "1e309", "NaN", "Infinity", "abc", "%00", "%ED%A0%80"]
#: Values of a query parameter, percent-encoded (%ED%A0%80 is a UTF-8-encoded surrogate).
HOSTILE_QUERY = ["NaN", "Infinity", "-Infinity", "1e309", "9223372036854775808", "-1",
                 f"{MARK}%00x", f"{MARK}%ED%A0%80x", "%FF%FE", f"{MARK}" * 50]


def _json(body: Any) -> bytes:
    text = json.dumps(body, allow_nan=True)  # NaN / Infinity as JSON's extensions
    return text.replace(json.dumps(_RAW_1E309), "1e309").encode()


def _resolve(schema: dict[str, Any], doc: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        node: Any = doc
        for part in schema["$ref"].lstrip("#/").split("/"):
            node = node[part]
        schema = node
    return schema


def _example(schema: dict[str, Any], doc: dict[str, Any]) -> dict[str, Any]:
    """A plausible body: hip A for the inputs, a patient with a marked MRN, and so on."""
    props = _resolve(schema, doc).get("properties", {})
    body: dict[str, Any] = {}
    for name, sub in props.items():
        if name in HIP_A:
            body[name] = HIP_A[name]
        elif name in ("identifier", "name", "notes"):
            body[name] = f"{MARK}-{name}"
        elif name in ("inputs",):
            body[name] = dict(HIP_A)
        elif name == "patient":
            body[name] = {"identifier": f"{MARK}-file"}
        elif "$ref" in sub and _resolve(sub, doc).get("type") == "object":
            body[name] = _example(sub, doc)
    return body


def _bodies(op: dict[str, Any], doc: dict[str, Any]) -> Iterator[tuple[str, bytes]]:
    content = op.get("requestBody", {}).get("content", {})
    if "text/csv" in content:
        for value in ("\x00", MARK + "\x00,1e309\nNaN,Infinity", "\ufeff" + "a" * 100):
            yield "text/csv", value.encode("utf-8", "surrogatepass")
        yield "text/csv", b"\xff\xfe\x00\x00" + MARK.encode()
    if "application/json" not in content:
        return
    schema = content["application/json"]["schema"]
    if "anyOf" in schema:
        schema = schema["anyOf"][0]
    base = _example(schema, doc)
    for whole in (float("nan"), _RAW_1E309, f"{MARK}\ud800", [], 7, None):
        yield "application/json", _json(whole)
    for value in HOSTILE_VALUES:
        yield "application/json", _json(dict.fromkeys(base or ["x"], value))
    for i, name in enumerate(base):
        for value in (HOSTILE_VALUES[i % len(HOSTILE_VALUES)],
                      HOSTILE_VALUES[(i + 4) % len(HOSTILE_VALUES)]):
            yield "application/json", _json({**base, name: value})
        if isinstance(base[name], dict) and base[name]:
            inner = next(iter(base[name]))
            yield "application/json", _json({**base, name: {**base[name], inner: "\x00"}})
    yield "application/json", b'{"identifier": "' + MARK.encode() + b'\xff\xfe"}'
    yield "application/json", b"{" * 5000
    yield "application/json", b"[" * 5000 + b"]" * 5000  # valid JSON, nested 5,000 deep


def _local_port(r: httpx.Response) -> int:
    stream = r.extensions["network_stream"]
    return int(stream.get_extra_info("socket").getsockname()[1])


def _requests(doc: dict[str, Any]) -> Iterator[tuple[str, str, str, str | None,
                                                     bytes | None, bool]]:
    """(method, path template, url, content type, body, must be 4xx) for every
    operation."""
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            params = op.get("parameters", [])
            path_params = [p["name"] for p in params if p["in"] == "path"]
            query_params = [p for p in params if p["in"] == "query"]
            plain = path
            for name in path_params:
                plain = plain.replace("{" + name + "}", "1")
            for name in path_params:
                for value in HOSTILE_IDS:
                    url = path.replace("{" + name + "}", value)
                    for other in path_params:
                        url = url.replace("{" + other + "}", "1")
                    yield method, path, url, None, None, True
            for p in query_params:
                typ = p["schema"].get("type")
                for value in HOSTILE_QUERY:
                    # invalid UTF-8 in a query is decoded with U+FFFD: valid text
                    bad = typ in ("integer", "boolean", "number") or "%00" in value or (
                        len(value) > 200)
                    yield method, path, f"{plain}?{p['name']}={value}", None, None, bad
            for ctype, body in _bodies(op, doc):
                yield method, path, plain, ctype, body, True


def test_every_operation_refuses_hostile_input(live_server: LiveServer) -> None:
    doc = httpx.get(live_server.url + "/openapi.json").json()
    assert len(doc["paths"]) >= 10
    failures: list[str] = []
    seen_operations = set()
    n = 0
    with live_server.api() as c:
        for method, path, url, ctype, body, must_refuse in _requests(doc):
            seen_operations.add((method, path))
            headers = {"Content-Type": ctype} if ctype else {}
            r = c.request(method.upper(), url, content=body, headers=headers)
            n += 1
            port = _local_port(r)
            if r.status_code >= 500 or (must_refuse and not 400 <= r.status_code < 500):
                failures.append(f"{method.upper()} {url} {ctype} {body!r:.120}: "
                                f"{r.status_code} {r.text[:200]}")
            # the same keep-alive connection answers the next request
            ok = c.get("/api/v1/analyses", params={"limit": 1})
            assert ok.status_code == 200, (method, url, ok.text)
            assert _local_port(ok) == port, f"connection closed after {method} {url}"
    assert not failures, "\n".join(failures[:40])
    assert n > 300
    # every operation with a parameter or a body got hostile values
    assert seen_operations == {(m, p) for p, ops in doc["paths"].items()
                               for m, op in ops.items()
                               if op.get("parameters") or op.get("requestBody")}
    log = live_server.log()
    assert MARK not in log, [line for line in log.splitlines() if MARK in line][:5]


def _raw_request(port: int, head: str, chunks: Iterator[bytes]) -> tuple[bytes, int]:
    """Send ``head`` then ``chunks`` until the server answers; the response's first bytes
    and how many body bytes were sent before it came."""
    sent = 0
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(head.encode())
        s.setblocking(False)
        for chunk in chunks:
            try:
                data = s.recv(4096)
                if data:
                    return data, sent
            except BlockingIOError:
                pass
            try:
                s.setblocking(True)
                s.sendall(chunk)
                sent += len(chunk)
            except OSError:
                break
            finally:
                s.setblocking(False)
        s.setblocking(True)
        return s.recv(4096), sent


def test_announced_large_body_is_413_without_reading_it(live_server: LiveServer) -> None:
    key = live_server.keys["clinician"]
    head = (f"POST /api/v1/compute HTTP/1.1\r\nHost: x\r\nX-API-Key: {key}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {50 * 2**20}\r\n\r\n")
    data, sent = _raw_request(live_server.port, head, iter([b" " * 65536] * 800))
    assert data.startswith(b"HTTP/1.1 413"), data[:200]
    assert sent < 8 * 2**20  # answered long before the 50 MB were sent
    assert b"limit of 1 MiB" in data or b"413" in data


def test_chunked_large_body_is_413_after_the_limit(live_server: LiveServer) -> None:
    key = live_server.keys["clinician"]
    head = (f"POST /api/v1/patients HTTP/1.1\r\nHost: x\r\nX-API-Key: {key}\r\n"
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
    piece = b" " * 65536
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    data, sent = _raw_request(live_server.port, head, iter([chunk] * 800))
    assert data.startswith(b"HTTP/1.1 413"), data[:200]
    assert sent < 10 * 2**20


@pytest.mark.parametrize("path", ["/api/v1/patients", "/api/v1/analyses/import",
                                  "/api/v1/fhir"])
def test_chunked_large_body_with_idempotency_key_is_413(live_server: LiveServer,
                                                        path: str) -> None:
    """The 413 holds when a middleware outside the routes (Idempotency-Key) reads the
    body, and the key is not spent: the same key then runs a normal request."""
    key = live_server.keys["clinician"]
    idem = f"big-{path.strip('/').replace('/', '-')}"
    head = (f"POST {path} HTTP/1.1\r\nHost: x\r\nX-API-Key: {key}\r\n"
            f"Idempotency-Key: {idem}\r\n"
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
    piece = b" " * 65536
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    data, sent = _raw_request(live_server.port, head, iter([chunk] * 160))  # 10 MiB
    assert data.startswith(b"HTTP/1.1 413"), data[:300]
    assert sent < 8 * 2**20
    with live_server.api() as c:
        if path == "/api/v1/patients":
            r = c.post(path, json={"identifier": f"{MARK}-idem"},
                       headers={"Idempotency-Key": idem})
            assert r.status_code == 201, r.text[:300]
        assert c.get("/api/v1/analyses", params={"limit": 1}).status_code == 200
    assert "HTTPException" not in live_server.log()


def test_number_of_400_digits_is_422_naming_the_field(live_server: LiveServer) -> None:
    body = json.dumps({**HIP_A, "r_mm": 0}).replace('"r_mm": 0', '"r_mm": ' + "9" * 400)
    with live_server.api() as c:
        for path in ("/api/v1/compute", "/api/v1/analyses"):
            r = c.post(path, content=body, headers={"Content-Type": "application/json"})
            assert r.status_code == 422, (path, r.text[:300])
            err = r.json()["detail"][0]
            assert err["loc"][-1] == "r_mm" and "finite number" in err["msg"]
            assert "input" not in err  # 400 digits are not echoed


def test_deeply_nested_fhir_body_is_4xx(live_server: LiveServer) -> None:
    with live_server.api() as c:
        for body in (b"[" * 5000 + b"]" * 5000, b'{"a":' * 5000 + b"1" + b"}" * 5000):
            r = c.post("/api/v1/fhir", content=body,
                       headers={"Content-Type": "application/fhir+json"})
            assert r.status_code == 422, r.text[:300]
            assert "nested deeper than 64 levels" in r.text


def test_upload_routes_keep_their_larger_limits(live_server: LiveServer) -> None:
    from app.core.limits import DEFAULT_LIMIT, body_limit

    assert body_limit("/api/v1/analyses/import") > 2 * 2**20
    assert body_limit("/api/v1/patients/import") > 2 * 2**20
    assert body_limit("/patients/7/import") > 2 * 2**20
    assert body_limit("/batch") > 20 * 2**20
    assert body_limit("/api/v1/compute") == DEFAULT_LIMIT
    # a 1.5 MiB saved analysis (padded JSON) is read and imported, not refused as too large
    with live_server.api() as c:
        saved = c.post("/api/v1/analyses", json=HIP_A).json()
        text = json.dumps(saved) + " " * (3 * 2**19)
        r = c.post("/api/v1/analyses/import", content=text,
                   headers={"Content-Type": "application/json"})
        assert r.status_code == 201, r.text[:300]
        big = c.post("/api/v1/analyses/import", content=text + " " * 2**20,
                     headers={"Content-Type": "application/json"})
        assert big.status_code == 413


def test_405_lists_every_allowed_method(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.delete("/api/v1/patients")
        assert r.status_code == 405
        assert {m.strip() for m in r.headers["allow"].split(",")} >= {"GET", "POST"}
        r = c.put("/api/v1/analyses/1")
        assert r.status_code == 405 and "GET" in r.headers["allow"]
        assert c.get("/api/v1/analyses", params={"limit": 1}).status_code == 200


@pytest.mark.parametrize("value", [f"{MARK}\x00", f"{MARK}\x07bell"])
def test_web_forms_refuse_control_characters(live_server: LiveServer, value: str) -> None:
    with httpx.Client(base_url=live_server.url, timeout=30) as anon:
        token = csrf_from(anon.get("/login").text)
        r = anon.post("/login", data={"username": value, "password": "x", "csrf_token": token,
                                      "next": "/"})
        assert r.status_code == 401
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/patients/new").text)
        r = c.post("/patients/new", data={"identifier": value, "csrf_token": token})
        assert r.status_code == 422, r.text[:300]
        assert c.get("/patients?q=" + quote(value)).status_code == 422
    with live_server.browser_client("admin", _admin_password()) as c:
        token = csrf_from(c.get("/admin/users").text)
        r = c.post("/admin/users", data={"username": value, "role": "clinician",
                                         "csrf_token": token})
        assert r.status_code == 422 and ("NUL" in r.text or "control characters" in r.text)
        token = csrf_from(c.get("/admin/api-keys").text)
        r = c.post("/admin/api-keys", data={"name": value, "role": "clinician",
                                            "csrf_token": token})
        assert r.status_code == 422
        assert c.get("/admin/audit", params={"user": value}).status_code == 422
    assert MARK not in live_server.log()


def _admin_password() -> str:
    from tests.conftest import ADMIN_PASSWORD

    return ADMIN_PASSWORD


def test_safe_text_type() -> None:
    from pydantic import TypeAdapter, ValidationError

    from app.schemas.text import MultilineText, SafeText

    one = TypeAdapter(SafeText)
    many = TypeAdapter(MultilineText)
    assert one.validate_python("Žiga Šimenc") == "Žiga Šimenc"
    assert many.validate_python("line 1\nline\t2") == "line 1\nline\t2"
    for bad in ("a\x00b", "a\ud800", "\udfff", "tab\there", "\x1b[31m"):
        with pytest.raises(ValidationError):
            one.validate_python(bad)
    for bad in ("a\x00b", "a\ud800", 3, True, None):
        with pytest.raises(ValidationError):
            many.validate_python(bad)


def test_500_keeps_the_connection_usable() -> None:
    """An unexpected error is answered 500 and does not reach the server (which would
    close the connection): the guard swallows it once the response is complete."""
    import asyncio

    from starlette.applications import Starlette
    from starlette.routing import Route

    from app.core.limits import KeepAliveGuard

    async def boom(request: Any) -> Any:
        raise RuntimeError(f"secret {MARK}")

    inner = Starlette(routes=[Route("/boom", boom)])
    app = KeepAliveGuard(inner.build_middleware_stack())
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "method": "GET", "path": "/boom", "raw_path": b"/boom",
             "root_path": "", "query_string": b"", "headers": [], "scheme": "http",
             "server": ("127.0.0.1", 80), "client": ("127.0.0.1", 1), "http_version": "1.1",
             "asgi": {"version": "3.0"}, "app": inner}
    # In a thread of its own: a browser test earlier in the session may leave an event
    # loop running in this one.
    with ThreadPoolExecutor(1) as pool:
        pool.submit(asyncio.run, app(scope, receive, send)).result()  # nothing escapes
    assert sent[0]["status"] == 500
