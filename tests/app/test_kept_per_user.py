"""Kept batch runs and kept activities are bounded per user: one user's runs never
evict another's (batch page over real HTTP; the activity store on its files)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import HIP_A, LiveServer, csrf_from

_CSV = ("l_mm,c_mm,h_mm,z_mm,x_mm,r_mm,ce_deg\n"
        + ",".join(str(HIP_A[k]) for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm",
                                          "ce_deg")) + "\n").encode()


def _run(c: Any) -> str:
    token = csrf_from(c.get("/batch").text)
    r = c.post("/batch", data={"csrf_token": token},
               files={"file": ("one.csv", _CSV, "text/csv")}, timeout=120)
    assert r.status_code == 200, r.text[:300]
    m = re.search(r'/batch/([A-Za-z0-9_-]+)/results\.csv', r.text)
    assert m
    return m.group(1)


def test_one_users_batch_runs_do_not_evict_anothers(live_server: LiveServer) -> None:
    from app.web.batch import KEEP_RUNS

    with live_server.browser_client("res") as res:
        theirs = _run(res)
        with live_server.browser_client("clin") as clin:
            mine = [_run(clin) for _ in range(KEEP_RUNS + 2)]
            assert clin.get(f"/batch/{mine[0]}/results.csv").status_code == 404  # own oldest
            assert clin.get(f"/batch/{mine[2]}/results.csv").status_code == 200
            assert clin.get(f"/batch/{mine[-1]}/results.csv").status_code == 200
        assert res.get(f"/batch/{theirs}/results.csv").status_code == 200


def test_one_users_activities_do_not_evict_anothers(tmp_path: Path) -> None:
    import numpy as np

    from app.services.activity_store import KEEP_PER_USER, keep_activity, kept_activity
    from app.services.errors import NotFound

    t = np.linspace(0.0, 1.0, 11)
    F = np.tile([10.0, 20.0, 230.0], (11, 1))
    args: dict[str, Any] = dict(name="walk.csv", t=t, F_pbw=F, time_column="t",
                                beta_normal_deg=49.4, beta_dysplastic_deg=10.0,
                                gamma_deg=70.3, r_mm=27.0)
    first = keep_activity(tmp_path, user_id=1, **args)
    many = [keep_activity(tmp_path, user_id=2 + i % 12, **args) for i in range(100)]
    assert kept_activity(tmp_path, first, 1).name == "walk.csv"  # 100 of others later
    assert len(list((tmp_path / "activities").glob("*.json"))) == 1 + 12 * KEEP_PER_USER
    with pytest.raises(NotFound):
        kept_activity(tmp_path, many[0], 2)  # user 2's own oldest went


def test_the_byte_budget_takes_from_the_user_holding_most() -> None:
    import time

    from app.services.batch import read_table, run_batch
    from app.web import batch as page

    run = run_batch(read_table(_CSV))
    half = page.KEEP_BYTES // 2 + 1
    with page._LOCK:
        page._RUNS.clear()
    small = page._keep(page._Kept(1, time.monotonic(), "a.csv", run, {}, {}, 1000))
    theirs = [page._keep(page._Kept(2, time.monotonic(), "b.csv", run, {}, {}, half))
              for _ in range(3)]
    with page._LOCK:
        assert list(page._RUNS) == [small, theirs[2]]  # user 2 gave up their own
        page._RUNS.clear()
