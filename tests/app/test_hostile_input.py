"""Malformed numbers and text over real HTTP: always a 4xx naming the field, never a 500,
and the keep-alive connection stays usable (SQLite and PostgreSQL)."""

from __future__ import annotations

import json

import pytest

from tests.conftest import HIP_A, LiveServer

_BODY = ('{"l_mm":199.1,"c_mm":60.9,"h_mm":143.1,"z_mm":60.6,"x_mm":17.4,"r_mm":22.5,'
         '"ce_deg":%s}')


@pytest.mark.parametrize(("raw", "needle"), [
    ("NaN", "finite number"), ("Infinity", "finite number"), ("-Infinity", "finite number"),
    ("1e309", "finite number"), ("true", "true/false was given"), ('"32"', "text was given"),
    ('"\\ud800"', "text was given"), ("null", "ce_deg"),
])
def test_bad_numbers_are_422_and_the_connection_survives(live_server: LiveServer, raw: str,
                                                         needle: str) -> None:
    with live_server.api() as c:
        headers = {"Content-Type": "application/json"}
        r = c.post("/api/v1/compute", content=_BODY % raw, headers=headers)
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert detail[0]["loc"][-1] == "ce_deg" and needle in detail[0]["msg"]
        assert "between -30 and 70 deg" in detail[0]["msg"] or raw == "null"
        # the same keep-alive connection answers the next valid request
        ok = c.post("/api/v1/compute", content=_BODY % "32", headers=headers)
        assert ok.status_code == 200
        assert ok.json()["results"]["force"]["R_bw"] > 2


def test_nested_and_optional_numbers_are_strict(live_server: LiveServer) -> None:
    with live_server.api() as c:
        for body in ({**HIP_A, "weight_kg": float("nan")}, {**HIP_A, "weight_kg": True},
                     {**HIP_A, "necrosis": {"theta_deg": 4, "phi_deg": "180", "size_deg": 28}}):
            r = c.post("/api/v1/compute", content=json.dumps(body),  # NaN as JSON NaN
                       headers={"Content-Type": "application/json"})
            assert r.status_code == 422, body
            assert r.json()["detail"][0]["loc"][-1] in ("weight_kg", "phi_deg")
