"""One history per analysis: a correction of an analysis that is already corrected is
refused (409, naming the current analysis), also when 20 arrive at once."""

from __future__ import annotations

import secrets
from concurrent.futures import ThreadPoolExecutor

from tests.conftest import HIP_A, LiveServer


def test_parallel_corrections_make_exactly_one(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = c.post("/api/v1/patients",
                     json={"identifier": f"FORK-{secrets.token_hex(4)}"}).json()["id"]
        first = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()

    def correct(i: int) -> tuple[int, str]:
        with live_server.api() as cc:
            r = cc.post(f"/api/v1/patients/{pid}/analyses",
                        json={**HIP_A, "ce_deg": 25.0 + i / 10, "previous_id": first["id"]})
            return r.status_code, r.text

    with ThreadPoolExecutor(20) as pool:
        results = list(pool.map(correct, range(20)))
    codes = sorted(code for code, _ in results)
    assert codes == [201] + [409] * 19, codes
    with live_server.api() as c:
        current = c.get(f"/api/v1/analyses/{first['id']}").json()["superseded_by"]
        assert current is not None
        for code, text in results:
            if code == 409:
                assert f"already corrected by analysis {current}" in text
        items = c.get(f"/api/v1/patients/{pid}/analyses").json()
        assert items["total"] == 2  # nothing half-stored
        # the current one can be corrected in turn
        r = c.post(f"/api/v1/patients/{pid}/analyses",
                   json={**HIP_A, "previous_id": current})
        assert r.status_code == 201
