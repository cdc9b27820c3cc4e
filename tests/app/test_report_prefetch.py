"""The PDF written ahead (app.services.reports.prefetch_report): after the result page, a
report worker with nothing else to do writes the PDF, and the click then gets those very
bytes without another render; never without workers (the server would hold its GIL) or
while a report somebody asked for is under way; a correction made after the prefetch
still shows on the old analysis' PDF; two requests for one PDF render it once. In-process
on SQLite with a real report worker process."""

from __future__ import annotations

import io
import threading
from typing import Any

import pytest
from pypdf import PdfReader

from app.core.db import Database
from app.models import Analysis, User
from app.schemas.inputs import HipInputs
from app.services import analyses, patients, pdf_pool, reports, users
from app.web.render import make_templates
from tests.conftest import HIP_A, ROOT

pytest.importorskip("weasyprint")


@pytest.fixture()
def env() -> Any:
    reports._pdf_cache.data.clear()
    return make_templates(str(ROOT / "templates")).env


def _text(pdf: bytes) -> str:
    return " ".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages)


def _patient_analysis(s: Any, name: str, ce_deg: float) -> tuple[User, Analysis]:
    user, _ = users.create_user(s, username=name, role="clinician",
                                password="figure-kestrel-29")
    p = patients.create_patient(s, patients.PatientData(identifier=name.upper()), user=user)
    # inputs of their own: no other test has drawn these pictures or written this PDF
    a = analyses.create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": ce_deg}), user=user,
                                 patient_id=p.id)
    return user, a


def _drain() -> None:
    """Wait for the background jobs queued so far (one thread: a job queued after them
    runs after them)."""
    reports._prefetcher.submit(lambda: None).result(timeout=180)


def _no_render(*_args: Any, **_kwargs: Any) -> Any:
    raise AssertionError("the PDF was rendered again")


def test_the_click_gets_the_pdf_written_ahead(sqlite_db: Database, pool: None, env: Any,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    with sqlite_db.session() as s:
        user, a = _patient_analysis(s, "prefetch-one", 31.1)
        # as the result page does: the pictures (in the worker), then the PDF after them
        assert reports.prefetch_figures(a) is True
        assert reports.prefetch_report(a, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is True
        # one at a time: a second view while it is under way queues nothing
        assert reports.prefetch_report(a, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is False
        _drain()
        key = reports._pdf_key(s, a, user)
        ahead = reports._pdf_cache.get(key)
        assert ahead is not None
        with monkeypatch.context() as m:
            m.setattr(pdf_pool, "run", _no_render)
            clicked = reports.report_pdf(env, s, a, user, base_dir=ROOT)
        # and it is already there: nothing more to queue
        assert reports.prefetch_report(a, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is False
    assert clicked == bytes(ahead) and clicked.startswith(b"%PDF")
    text = _text(clicked)
    assert "PREFETCH-ONE" in text and "31.1" in text  # this patient's, this analysis' ϑCE


def test_no_prefetch_without_workers_or_while_a_report_is_made(
        sqlite_db: Database, env: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    with sqlite_db.session() as s:
        user, a = _patient_analysis(s, "prefetch-none", 31.2)
        assert not pdf_pool.active()
        assert reports.prefetch_report(a, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is False
        monkeypatch.setattr(pdf_pool, "active", lambda: True)
        monkeypatch.setattr(pdf_pool, "_busy", 1)  # somebody's report is under way
        # queued, but when its turn comes the workers are busy: it gives way
        assert reports.prefetch_report(a, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is True
        _drain()
        assert reports._pdf_cache.get(reports._pdf_key(s, a, user)) is None


def test_a_correction_after_the_prefetch_shows_on_the_old_pdf(sqlite_db: Database, pool: None,
                                                              env: Any) -> None:
    with sqlite_db.session() as s:
        user, old = _patient_analysis(s, "prefetch-corr", 31.3)
        assert reports.prefetch_report(old, user, new_session=sqlite_db.session, env=env,
                                       base_dir=ROOT) is True
        _drain()
        ahead = reports._pdf_cache.get(reports._pdf_key(s, old, user))
        assert ahead is not None and "SUPERSEDED" not in _text(bytes(ahead))
        new = analyses.create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": 30.0}),
                                       user=user, previous_id=old.id)
        old_id, new_id, uid = old.id, new.id, user.id
    with sqlite_db.session() as s:
        fresh, reader = s.get(Analysis, old_id), s.get(User, uid)
        assert fresh is not None and reader is not None and fresh.superseded_by == new_id
        after = reports.report_pdf(env, s, fresh, reader, base_dir=ROOT)
    assert f"SUPERSEDED by analysis #{new_id}" in _text(after)


def test_two_requests_for_one_pdf_render_it_once(sqlite_db: Database, env: Any,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    with sqlite_db.session() as s:
        user, a = _patient_analysis(s, "prefetch-twice", 31.4)
        aid, uid = a.id, user.id
    run = pdf_pool.run
    calls: list[str] = []
    started = threading.Event()

    def counting(fn: Any, *args: Any, **kwargs: Any) -> Any:
        if fn is reports._pdf_job:
            calls.append(fn.__name__)
            started.set()
        return run(fn, *args, **kwargs)

    monkeypatch.setattr(pdf_pool, "run", counting)
    out: list[bytes] = []

    def click() -> None:
        with sqlite_db.session() as s:
            record, reader = s.get(Analysis, aid), s.get(User, uid)
            assert record is not None and reader is not None
            out.append(reports.report_pdf(env, s, record, reader, base_dir=ROOT))

    first = threading.Thread(target=click)
    first.start()
    assert started.wait(120)  # the first request is rendering now
    second = threading.Thread(target=click)
    second.start()
    first.join(120)
    second.join(120)
    assert calls == ["_pdf_job"]
    assert len(out) == 2 and out[0] == out[1] and out[0].startswith(b"%PDF")
