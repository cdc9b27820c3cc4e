"""Structured logs: JSON lines with the route template, never patient data."""

from __future__ import annotations

import json
import secrets
import time

from tests.conftest import HIP_A, LiveServer


def test_logs_are_json_without_patient_data(live_server: LiveServer) -> None:
    mrn = f"LOG-{secrets.token_hex(4)}"
    name = f"Secretname{secrets.token_hex(3)}"
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn, "name": name}).json()["id"]
        c.get("/api/v1/patients", params={"query": name})
        made = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A)
        made.raise_for_status()
        c.get(f"/api/v1/analyses/{made.json()['id']}/report.pdf").raise_for_status()
    with live_server.browser_client() as web:
        web.get("/patients", params={"q": mrn})
    # the request line is written just after the response is sent: wait for it
    for _ in range(100):
        log = live_server.log()
        records = [json.loads(line) for line in log.splitlines() if line.startswith("{")]
        requests = [r for r in records if r.get("msg") == "request"]
        routes = {r["route"] for r in requests}
        if "/patients" in routes:
            break
        time.sleep(0.05)
    assert mrn not in log and name not in log
    assert "/api/v1/patients/{patient_id}/analyses" in routes and "/patients" in routes
    assert all({"ts", "level", "status", "duration_ms", "request_id"} <= set(r)
               for r in requests)
    # The PDF was made, but WeasyPrint's step-by-step INFO lines stay out of the log.
    assert "/api/v1/analyses/{analysis_id}/report.pdf" in routes
    assert not [r for r in records if r.get("logger", "").startswith(("weasyprint", "fontTools"))
                and r.get("level") == "info"]
