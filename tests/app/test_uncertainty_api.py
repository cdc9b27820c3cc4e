"""``results.uncertainty`` of ``POST /api/v1/compute`` over real HTTP (issue 22)."""

from __future__ import annotations

from tests.conftest import HIP_A, LiveServer


def test_compute_carries_the_uncertainty(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=HIP_A)
        assert r.status_code == 200, r.text
        u = r.json()["results"]["uncertainty"]
        lo, hi = u["intervals"]["pmax_mpa"]
        assert lo < 2.46 < hi  # hip A, 70 kg (Daniel 2004, Tab. 5.5)
        p = u["probabilities"]["peak_stress"]["at_risk"]
        assert 0 <= p <= 1
        assert abs(sum(u["shares"].values()) - 1) < 1e-12
        assert "uncertainty" not in r.json()["inputs"]
        again = c.post("/api/v1/compute", json=HIP_A).json()["results"]["uncertainty"]
        assert again == u  # deterministic
        widths = []
        for ce in (1, 6):
            body = {**HIP_A, "uncertainty": {"sigma": {"ce_deg": ce}}}
            got = c.post("/api/v1/compute", json=body)
            assert got.status_code == 200, got.text
            lo, hi = got.json()["results"]["uncertainty"]["intervals"]["pmax_mpa"]
            widths.append(hi - lo)
        assert widths[1] > widths[0]
        bad = c.post("/api/v1/compute", json={**HIP_A, "uncertainty": {"sigma": {"ce_deg": -1}}})
        assert bad.status_code == 422 and "ce_deg" in bad.text
        unknown = c.post("/api/v1/compute",
                         json={**HIP_A, "uncertainty": {"sigma": {"theta": 1}}})
        assert unknown.status_code == 422 and "theta" in unknown.text
