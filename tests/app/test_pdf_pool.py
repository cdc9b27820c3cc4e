"""PDF worker processes (app.services.pdf_pool): the report is written by a worker, not
the calling process; a worker that dies is replaced and its report written in the
calling process; without workers everything is written in the calling process."""

from __future__ import annotations

import io
import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from pypdf import PdfReader

from app.services import pdf_pool
from app.services.reports import html_to_pdf
from tests.conftest import ROOT

pytest.importorskip("weasyprint")

HTML = "<h1>HIPSTRESS</h1><p>p<sub>max</sub>/W<sub>B</sub> = 3582 m⁻²</p>"


def _text(pdf: bytes) -> str:
    return "".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages)


def _refused(html: str, base_dir: Path) -> bytes:
    raise AssertionError("written in the calling process")


@pytest.fixture
def pool() -> Iterator[None]:
    pdf_pool.start(1)
    try:
        yield
    finally:
        pdf_pool.stop()


def test_without_workers_the_calling_process_writes(monkeypatch: pytest.MonkeyPatch) -> None:
    assert not pdf_pool.active()
    calls: list[str] = []

    def here(html: str, base_dir: Path) -> bytes:
        calls.append(html)
        return html_to_pdf(html, base_dir=base_dir)

    pdf = pdf_pool.write_pdf(HTML, ROOT, here)
    assert calls == [HTML] and "3582" in _text(pdf)
    pdf_pool.start(0)  # 0 workers: still none
    assert not pdf_pool.active()


def test_a_worker_writes_the_report(pool: None) -> None:
    assert pdf_pool.active()
    warm = pdf_pool.write_pdf(HTML, ROOT, _refused, warm_up=True)
    pdf = pdf_pool.write_pdf(HTML.replace("3582", "1782"), ROOT, _refused)
    assert "3582" in _text(warm) and "1782" in _text(pdf)
    workers = list(pdf_pool._pool._processes)  # type: ignore[union-attr]
    assert workers and os.getpid() not in workers


def test_a_dead_worker_is_replaced_and_its_report_written_here(pool: None) -> None:
    pdf_pool.write_pdf(HTML, ROOT, _refused)  # the worker runs
    old = pdf_pool._pool
    for pid in list(old._processes):  # type: ignore[union-attr]
        os.kill(pid, signal.SIGKILL)
    here: list[str] = []

    def fallback(html: str, base_dir: Path) -> bytes:
        here.append(html)
        return html_to_pdf(html, base_dir=base_dir)

    # the broken pool is noticed by the next report (at once, or after the one that
    # was queued when it died)
    for _ in range(3):
        pdf = pdf_pool.write_pdf(HTML, ROOT, fallback)
        if here:
            break
    assert here and "3582" in _text(pdf)
    assert pdf_pool._pool is not old and pdf_pool.active()
    # the new worker writes the next report
    assert "1782" in _text(pdf_pool.write_pdf(HTML.replace("3582", "1782"), ROOT, _refused))
