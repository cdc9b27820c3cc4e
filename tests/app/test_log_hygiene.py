"""Logs without personal data, proven (issue 12 part 2): error paths — database errors
provoked on purpose, model errors, validation errors, hostile text — driven with
recognisable patient values, then the server log is scanned for them; database errors
never carry their statement parameters or PostgreSQL's quoted values."""

from __future__ import annotations

import logging
import secrets
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy.exc import DBAPIError

from app.core.db import Database
from app.core.logging import JsonFormatter, PlainFormatter, scrub
from app.models import Patient
from tests.conftest import BACKENDS, HIP_A, LiveServer, csrf_from, make_database_url


class _Tolerant:
    """A client whose requests may fail in any way (500, reset): only the log matters
    here; the answers to hostile input are the subject of test_hostile_input."""

    def __init__(self, client: httpx.Client) -> None:
        self.client = client

    def __getattr__(self, verb: str) -> Any:
        def call(*args: Any, **kwargs: Any) -> httpx.Response | None:
            try:
                return getattr(self.client, verb)(*args, **kwargs)  # type: ignore[no-any-return]
            except httpx.TransportError:
                return None
        return call


def _marker() -> str:
    return f"Quillby{secrets.token_hex(4)}"


def test_error_paths_leave_no_patient_values_in_the_log(live_server: LiveServer) -> None:
    marks = [_marker() for _ in range(8)]
    with live_server.api() as api:
        c = _Tolerant(api)
        ok = api.post("/api/v1/patients", json={"identifier": marks[0], "name": marks[1]})
        assert ok.status_code == 201, ok.text
        pid = ok.json()["id"]
        # the same identifier again: a unique-key conflict
        c.post("/api/v1/patients", json={"identifier": marks[0], "name": marks[2]})
        # NUL bytes and lone surrogates (PostgreSQL refuses them in text)
        c.post("/api/v1/patients", json={"identifier": f"{marks[3]}\u0000",
                                         "name": f"{marks[3]}\u0000x"})
        c.post("/api/v1/patients", content=('{"identifier": "' + marks[4] +
                                            '", "name": "\\ud800' + marks[4] + '"}').encode(),
               headers={"content-type": "application/json"})
        # values far beyond the columns
        c.post("/api/v1/patients", json={"identifier": marks[5] * 40, "name": marks[5] * 80})
        # model and validation errors carrying the patient's values in the query and body
        c.post(f"/api/v1/patients/{pid}/analyses", json={**HIP_A, "ce_deg": -89.0,
                                                         "note": marks[6]})
        c.get("/api/v1/patients", params={"query": marks[6] + "\u0000"})
        c.get("/api/v1/patients", params={"query": marks[6] * 50})
    with live_server.browser_client() as browser:
        web = _Tolerant(browser)
        web.get("/patients", params={"q": marks[7] + "\u0000"})
        form = web.get("/patients/new")  # a reset above may have closed the connection
        form = form if form is not None else browser.get("/patients/new")
        web.post("/patients/new", data={"identifier": marks[7] + "\u0000",
                                        "name": marks[7], "csrf_token": csrf_from(form.text)})
    with httpx.Client(base_url=live_server.url) as anon:  # the login user name
        token = csrf_from(anon.get("/login").text)
        r = anon.post("/login", data={"username": marks[7] + "\u0000", "password": "x" * 12,
                                      "csrf_token": token, "next": "/"})
        assert r.status_code == 401  # not a 500
    time.sleep(0.5)  # the request log line follows the response
    log = live_server.log()
    assert "request" in log
    for m in marks:
        assert m not in log, f"{m} in the server log"
    assert "[parameters:" not in log and "DETAIL:  Key" not in log


@pytest.mark.parametrize("backend", BACKENDS)
def test_database_errors_never_carry_values(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    db = Database(url)
    try:
        db.migrate()
        mrn, name = _marker(), _marker()
        with db.session() as s:
            s.add(Patient(identifier=mrn, name=name))
            s.commit()
        caught: list[BaseException] = []
        for bad in ({"identifier": mrn, "name": name},  # duplicate key (PG quotes it)
                    {"identifier": None, "name": name}):  # NOT NULL (PG quotes the row)
            with db.session() as s:
                s.add(Patient(**bad))
                with pytest.raises(DBAPIError) as info:
                    s.flush()
                caught.append(info.value)
        for exc in caught:
            assert "[parameters:" not in str(exc)
            record = logging.LogRecord("hipstress", logging.ERROR, __file__, 1,
                                       "db failed: %s", (exc,), (type(exc), exc, None))
            for fmt in (JsonFormatter(), PlainFormatter()):
                out = fmt.format(record)
                assert mrn not in out and name not in out, out
    finally:
        db.dispose()
        if schema is not None:
            schema.drop()


def test_scrub_removes_quoted_values() -> None:
    text = ('(psycopg.errors.UniqueViolation) duplicate key value violates unique '
            'constraint "uq"\nDETAIL:  Key (identifier)=(MRN-77) already exists.\n'
            '[SQL: INSERT ...]\n[parameters: {\'identifier\': \'MRN-77\'}]\n'
            'Failing row contains (1, Ana Novak, null).')
    out = scrub(text)
    assert "MRN-77" not in out and "Ana Novak" not in out and "[SQL: INSERT ...]" in out
    assert scrub("plain message") == "plain message"


def test_a_cjk_patient_name_in_a_pdf_leaves_no_letter_in_the_log(
        live_server: LiveServer) -> None:
    # WeasyPrint logs each character its fonts lack; the filter keeps the kind of
    # problem and drops the characters (and their code points)
    import shutil
    import subprocess

    name = f"김민수 {_marker()}"
    with live_server.api() as api:
        p = api.post("/api/v1/patients", json={"identifier": _marker(), "name": name})
        assert p.status_code == 201, p.text
        a = api.post(f"/api/v1/patients/{p.json()['id']}/analyses", json=HIP_A)
        assert a.status_code == 201, a.text
        pdf = api.get(f"/api/v1/analyses/{a.json()['id']}/report.pdf", timeout=120)
        assert pdf.status_code == 200 and pdf.content[:5] == b"%PDF-"
        api.get("/healthz")  # a request after the PDF: its line ends the wait
    hangul = bool(shutil.which("fc-list")) and bool(subprocess.run(
        ["fc-list", ":lang=ko"], capture_output=True, text=True).stdout.strip())
    for _ in range(200):
        log = live_server.log()
        if '"/healthz"' in log and (hangul or ".notdef glyph" in log):
            break
        time.sleep(0.05)
    for ch in ("김", "민", "수", "U+AE40", "U+BBFC", "U+C218", "\\uae40", "\\ubbfc"):
        assert ch not in log, ch
    assert name.split()[1] not in log
    if not hangul:  # the warning was given (once per worker), without its characters
        assert 'unsupported by fonts: \\"...\\" (U+...)' in log
        assert log.count(".notdef glyph") < 3


def test_font_warnings_carry_no_text_under_any_logging_setup(
        caplog: pytest.LogCaptureFixture) -> None:
    # pytest's own handler, not configure_logging's: the filter on WeasyPrint's logger
    # still removes the letters
    from weasyprint import HTML

    import app.core.logging  # noqa: F401 - installs the filter

    with caplog.at_level(logging.WARNING, logger="weasyprint"):
        HTML(string="<p>Patient 이서연 Quillby</p>").write_pdf()
    text = caplog.text
    assert not any(ch in text for ch in "이서연") and "U+C774" not in text
    for r in caplog.records:
        assert r.getMessage().isascii()
