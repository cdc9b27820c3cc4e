"""Report workers (app.services.pdf_pool): the stress maps and the PDF of a report are
made in a worker process, not the calling one, and equal what the calling process makes;
a worker that dies is replaced and its job done in the calling process; without workers
everything runs in the calling process."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pypdf import PdfReader

from app.schemas.inputs import HipInputs
from app.services import pdf_pool, report_figures, reports
from app.services.compute import compute
from tests.conftest import HIP_A_NECROSIS, ROOT

pytest.importorskip("weasyprint")

HTML = "<h1>HIPSTRESS</h1><p>p<sub>max</sub>/W<sub>B</sub> = 3582 m⁻²</p>"


def _text(pdf: bytes) -> str:
    return "".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages)


def test_without_workers_jobs_run_in_the_calling_process() -> None:
    assert not pdf_pool.active()
    assert pdf_pool.run(os.getpid) == os.getpid()
    pdf_pool.start(0)  # 0 workers: still none
    assert not pdf_pool.active()
    assert "3582" in _text(pdf_pool.run(reports._pdf_job, HTML, str(ROOT), False))


def test_a_worker_draws_the_maps_and_writes_the_pdf(pool: None) -> None:
    assert pdf_pool.active()
    worker = pdf_pool.run(os.getpid)
    assert worker != os.getpid()
    warm = pdf_pool.run(reports._pdf_job, HTML, str(ROOT), True, every_worker=True)
    pdf = pdf_pool.run(reports._pdf_job, HTML.replace("3582", "1782"), str(ROOT), False)
    assert "3582" in _text(warm) and "1782" in _text(pdf)
    # the pictures of a report: the same as drawn here, all four of a necrosis
    inputs = HipInputs(**HIP_A_NECROSIS).model_dump(mode="json")
    results = compute(HipInputs(**HIP_A_NECROSIS))
    there = pdf_pool.run(report_figures._draw_job, 7, inputs, results, "x", True, "left")
    here = report_figures._draw_job(7, inputs, results, "x", True, "left")
    assert there == here and there[1] is True
    assert all(v and len(v) > 1000 for v in there[0].values())
    assert pdf_pool.run(os.getpid) == worker  # one worker, kept


def test_a_dead_worker_is_replaced_and_its_job_done_here(pool: None) -> None:
    worker = pdf_pool.run(os.getpid)
    old = pdf_pool._pool
    os.kill(worker, signal.SIGKILL)
    # the broken pool is noticed by the next job (at once, or after the one that was
    # under way when it died), which then runs here
    for _ in range(3):
        pid = pdf_pool.run(os.getpid)
        if pid == os.getpid():
            break
    assert pid == os.getpid()
    assert pdf_pool._pool is not old and pdf_pool.active()
    new = pdf_pool.run(os.getpid)  # a new worker does the next job
    assert new not in (worker, os.getpid())


_PARENT = """
import os, sys, time
from app.services import pdf_pool
pdf_pool.start(1)
print(pdf_pool.run(os.getpid), flush=True)
if sys.argv[1] == "kill":
    os.kill(os.getpid(), 9)  # no shutdown code runs
pdf_pool.stop()
print("stopped", flush=True)
"""


def _gone(pid: int, seconds: float = 15.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        # a zombie of an exited child counts as gone (it has no parent to reap it here)
        try:
            if Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] == "Z":
                return True
        except (FileNotFoundError, IndexError):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize("how", ["stop", "kill"])
def test_workers_end_with_their_server(how: str) -> None:
    """Stopped, or killed with SIGKILL: the server's worker does not outlive it."""
    proc = subprocess.run([sys.executable, "-c", _PARENT, how], capture_output=True,
                          text=True, timeout=120, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines = proc.stdout.split()
    worker = int(lines[0])
    assert (proc.returncode == -signal.SIGKILL) == (how == "kill"), proc.stderr[-2000:]
    assert ("stopped" in lines) == (how == "stop")
    assert _gone(worker), f"worker {worker} outlived its server ({how})"
