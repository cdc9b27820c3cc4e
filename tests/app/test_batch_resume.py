"""``hipstress batch --store`` killed in the middle (SIGKILL) and run again: the stored
prefix is whole transactions, the rerun stores only what is missing, no duplicates, and
the total equals the file's good rows (SQLite and PostgreSQL)."""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from app.services.batch import CHUNK_ROWS
from tests.conftest import HIP_A, HIPSTRESS, ROOT, make_database_url

N_ROWS = 3000


def _file(path: Path) -> None:
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(["identifier", *HIP_A])
    for i in range(N_ROWS):
        hip = dict(HIP_A, ce_deg=20.0 + (i % 200) / 10)
        # every third row without an identifier (an analysis without a patient)
        w.writerow(["" if i % 3 == 2 else f"RESUME-{i // 2}", *hip.values()])
    path.write_text(out.getvalue())


def _env(url: str, tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update(HIPSTRESS_DATABASE_URL=url, HIPSTRESS_DATA_DIR=str(tmp),
               PYTHONPATH=str(ROOT))
    return env


def _counts(db: Any) -> tuple[int, int, int]:
    from sqlalchemy import func, select

    from app.models import Analysis, BatchRunRow, Patient

    with db.session() as s:
        return (s.scalar(select(func.count()).select_from(Analysis)) or 0,
                s.scalar(select(func.count()).select_from(BatchRunRow)) or 0,
                s.scalar(select(func.count()).select_from(Patient)) or 0)


@pytest.mark.parametrize("kind", ["sqlite", "postgres"])
def test_sigkill_then_rerun_stores_each_row_once(kind: str, tmp_path: Path) -> None:
    from sqlalchemy import func, select

    from app.core.db import Database
    from app.models import Analysis, AuditEvent, BatchRun, BatchRunRow
    from app.services.users import create_user

    url, schema = make_database_url(kind, tmp_path)
    db = Database(url)
    try:
        db.migrate()
        with db.session() as s:
            create_user(s, username="doc", role="clinician", password="a-long-password-1")
        src = tmp_path / "many.csv"
        _file(src)
        cmd = [HIPSTRESS, "batch", str(src), "-o", str(tmp_path / "out.csv"), "--store",
               "--user", "doc", "--no-progress"]
        proc = subprocess.Popen(cmd, env=_env(url, tmp_path), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        try:
            while proc.poll() is None and _counts(db)[1] < CHUNK_ROWS:
                time.sleep(0.02)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == -signal.SIGKILL, "the run ended before it was killed"
        analyses, recorded, _ = _counts(db)
        # whole transactions only: every stored analysis is a recorded row of the run
        assert 0 < recorded < N_ROWS and analyses == recorded
        assert recorded % CHUNK_ROWS == 0

        p = subprocess.run(cmd, env=_env(url, tmp_path), capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0, p.stderr
        assert f"{recorded} rows were stored before by this run" in p.stderr
        assert f"stored {N_ROWS - recorded} analyses" in p.stderr
        analyses, recorded, patients = _counts(db)
        assert analyses == recorded == N_ROWS
        assert patients == len({i // 2 for i in range(N_ROWS) if i % 3 != 2})
        with db.session() as s:
            rows = s.execute(select(BatchRunRow.row, BatchRunRow.analysis_id)).all()
            assert sorted(r for r, _ in rows) == list(range(2, N_ROWS + 2))  # each once
            assert len({a for _, a in rows}) == N_ROWS
            run = s.scalars(select(BatchRun)).one()
            assert (run.rows_good, run.rows_stored) == (N_ROWS, N_ROWS)
            assert run.finished_at is not None
            creates = s.scalar(select(func.count()).select_from(AuditEvent).where(
                AuditEvent.action == "analysis.create"))
            assert creates == N_ROWS  # no audit row of a rolled-back analysis
            assert s.scalar(select(func.count(func.distinct(Analysis.id)))) == N_ROWS
        out = list(csv.DictReader((tmp_path / "out.csv").open()))
        ids = [int(r["analysis_id"]) for r in out]
        assert len(ids) == N_ROWS and sorted(ids) == sorted(a for _, a in rows)
        # a third run stores nothing
        p = subprocess.run(cmd, env=_env(url, tmp_path), capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0 and "stored 0 analyses" in p.stderr, p.stderr
        assert _counts(db)[0] == N_ROWS
    finally:
        db.dispose()
        if schema is not None:
            schema.drop()


def test_the_page_stores_a_file_once_and_names_the_run(live_server: Any) -> None:
    import re

    from tests.conftest import csrf_from

    body = io.StringIO()
    w = csv.writer(body)
    w.writerow(["identifier", *HIP_A])
    tag = os.urandom(4).hex()
    for i in range(12):
        w.writerow([f"PAGE-{tag}-{i}", *dict(HIP_A, ce_deg=20.0 + i).values()])
    data = body.getvalue().encode()

    def upload(c: Any) -> str:
        token = csrf_from(c.get("/batch").text)
        r = c.post("/batch", data={"csrf_token": token, "store": "on"},
                   files={"file": ("page.csv", data, "text/csv")}, timeout=300)
        assert r.status_code == 200, r.text[:300]
        return r.text

    with live_server.browser_client("clin") as c:
        first = upload(c)
        assert "Stored 12 analyses" in first and 'id="stored-before"' not in first
        run = re.search(r"Run (\d+): <span id=\"stored-count\">12</span> of 12", first)
        assert run, first[first.find('id="stored"'):][:400]
        ids = re.findall(r'href="/analyses/(\d+)"', first)
        again = upload(c)
        assert "Stored 0 analyses" in again
        assert f"12 rows of this file were stored before by run {run.group(1)}" in again
        assert re.findall(r'href="/analyses/(\d+)"', again) == ids  # the same records
        found = c.get("/patients", params={"q": f"PAGE-{tag}-3"}).text
        assert found.count(f"PAGE-{tag}-3</a>") == 1
    with live_server.api("admin") as api:
        listed = api.get("/api/v1/analyses", params={"limit": 100}).json()
        assert len([a for a in listed["items"] if str(a["id"]) in ids]) == 12
    assert '"msg": "batch rows stored"' in live_server.log()
