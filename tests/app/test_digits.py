"""Numbers in request text that ``str.isdigit()`` accepts and ``int()`` does not
(superscripts, circled digits) or that ``int()`` refuses for their length: answered as
bad input, never a 500 (found by the random form test on PostgreSQL: ``patient_id="¹"``)."""

from __future__ import annotations

import socket

import pytest

from app.core.numbers import whole_number
from tests.conftest import ADMIN_PASSWORD, HIP_A, LiveServer, csrf_from

ODD = ["¹", "²³", "①", "٣", "1" * 5000, "-1", "1e3", " 12 "]


def test_whole_number() -> None:
    assert [whole_number(s) for s in ODD] == [None, None, None, None, None, None, None, 12]
    assert whole_number("0") == 0 and whole_number("0", low=1) is None
    assert whole_number(str(2**31 - 1), high=2**31) == 2**31 - 1
    assert whole_number(str(2**31), high=2**31) is None
    assert whole_number("9" * 18) == 10**18 - 1 and whole_number("9" * 19) is None
    assert whole_number(None) is None and whole_number("") is None


def _form(token: str, **changes: str) -> dict[str, str]:
    data = {k: str(v) for k, v in HIP_A.items()}
    return {**data, "csrf_token": token, **changes}


@pytest.mark.parametrize("value", ODD)
def test_odd_digits_in_forms_and_filters_never_500(live_server: LiveServer,
                                                   value: str) -> None:
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/analyses/new").text)
        for field in ("patient_id", "previous_id"):
            r = c.post("/analyses/new", data=_form(token, **{field: value}))
            # (" 12 " is a real id: a correction of analysis 12, or 409 if it has one)
            assert r.status_code in (303, 404, 409, 422), (field, r.status_code,
                                                           r.text[-300:])
        for page in ("/research/activity", "/research/cup"):
            token = csrf_from(c.get(page).text)
            r = c.post(page, data={"csrf_token": token, "example": "1", "at": value})
            assert r.status_code in (200, 422), (page, r.status_code, r.text[-300:])
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        r = adm.get("/admin/audit", params={"record": value})
        assert r.status_code in (200, 422), r.text[-300:]
    # a Content-Length of odd digits is refused before the body is read (raw socket:
    # HTTP clients refuse to send it)
    if whole_number(value) is not None:
        return
    host, port = live_server.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(b"POST /api/v1/compute HTTP/1.1\r\nHost: x\r\nContent-Length: "
                     + value.encode("utf-8") + b"\r\nConnection: close\r\n\r\n{}")
        status = sock.recv(64).split(b" ")[1]
    assert status == b"400", status
