"""Hardening (issue 12 part 6): a valid OpenAPI document whose every ``$ref`` resolves,
bounded id path parameters (viewer and pages), formula-safe CSV exports, a WeasyPrint URL
fetcher restricted to our static files, private database and key files."""

from __future__ import annotations

import csv
import http.server
import io
import logging
import os
import stat
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.core.csvsafe import csv_cell, csv_uncell
from tests.conftest import HIP_A, ROOT, LiveServer

FORMULAS = ["=HYPERLINK(\"http://evil\")", "+1+1", "-2+3", "@SUM(A1)", "\t=1", "\r=1"]


# --- OpenAPI ---------------------------------------------------------------------------


def _refs(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "$ref" and isinstance(v, str):
                yield v
            else:
                yield from _refs(v)
    elif isinstance(node, list):
        for v in node:
            yield from _refs(v)


def _resolve(doc: dict[str, Any], ref: str) -> Any:
    assert ref.startswith("#/"), ref
    node: Any = doc
    for part in ref[2:].split("/"):
        part = part.replace("~1", "/").replace("~0", "~")
        assert isinstance(node, dict) and part in node, f"{ref} does not resolve"
        node = node[part]
    return node


def test_openapi_document_is_valid_and_every_ref_resolves(tmp_path: Path) -> None:
    from openapi_spec_validator import validate

    from app.core.config import Settings
    from app.main import create_app

    app = create_app(Settings(data_dir=tmp_path, database_url=f"sqlite:///{tmp_path}/x.db",
                              secret_key="k" * 48))
    doc = app.openapi()
    validate(doc)  # the OpenAPI 3.1 meta-schema
    refs = set(_refs(doc))
    assert "#/components/schemas/ModelDomainErrorResponse" in refs
    for ref in refs:  # the validator resolves references lazily: check each one
        _resolve(doc, ref)
    assert app.openapi() is doc  # built once


# --- ids -------------------------------------------------------------------------------


@pytest.mark.parametrize("big", [2**31, 2**63, 2**64 + 5])
def test_huge_ids_are_refused_not_500(live_server: LiveServer, big: int) -> None:
    paths = [f"/viewer/analyses/{big}", f"/viewer/analyses/{big}/muscles",
             f"/viewer/analyses/{big}/scene.viser", f"/viewer/analyses/{big}/static",
             f"/analyses/{big}", f"/analyses/{big}/report", f"/analyses/{big}/report.pdf",
             f"/analyses/{big}/export.csv", f"/patients/{big}", f"/patients/{big}/export"]
    with live_server.browser_client() as c:
        for p in paths:
            r = c.get(p)
            assert r.status_code in (404, 422), (p, r.status_code)
    with live_server.api() as api:
        for p in (f"/api/v1/analyses/{big}", f"/api/v1/patients/{big}",
                  f"/api/v1/patients/{big}/analyses", f"/api/v1/analyses/{big}/report.pdf"):
            assert api.get(p).status_code in (404, 422), p


def test_huge_viewer_id_websocket_is_closed(live_server: LiveServer) -> None:
    from websockets.exceptions import InvalidStatus, WebSocketException
    from websockets.sync.client import connect

    url = live_server.url.replace("http", "ws") + f"/viewer/analyses/{2**63}"
    with pytest.raises((InvalidStatus, WebSocketException, OSError)):
        with connect(url, subprotocols=["viser-v1.1.1"],  # type: ignore[list-item]
                     additional_headers={"X-API-Key": live_server.keys["clinician"]},
                     open_timeout=10) as ws:
            ws.recv(timeout=10)  # a refused connection never yields a message


# --- CSV -------------------------------------------------------------------------------


def test_csv_cell_escapes_formulas_and_round_trips() -> None:
    for raw in FORMULAS:
        assert csv_cell(raw) == "'" + raw
        assert csv_uncell(csv_cell(raw)) == raw
    assert csv_cell(-1.5) == "-1.5" and csv_cell(None) == "" and csv_cell("Ana") == "Ana"
    assert csv_uncell("'quoted") == "'quoted"  # a real leading quote is kept
    assert csv_cell("-0.1", keep_numbers=True) == "-0.1"
    assert csv_cell("-2+3", keep_numbers=True) == "'-2+3"


def test_analysis_csv_export_escapes_text_cells() -> None:
    from app.services.reports import export_csv

    public = {"patient": {"name": "=HYPERLINK(\"http://evil\",\"x\")", "identifier": "@A1"},
              "inputs": {**HIP_A, "x_mm": -3.5}, "results": {"note": "+cmd"}}
    rows = {r[0]: r[1] for r in csv.reader(io.StringIO(export_csv(public)))}
    assert rows["patient.name"].startswith("'=")
    assert rows["patient.identifier"] == "'@A1"
    assert rows["results.note"] == "'+cmd"
    assert rows["inputs.x_mm"] == "-3.5"  # numbers stay numbers


def test_analysis_csv_round_trips_through_import() -> None:
    from app.services.archive import _load_csv
    from app.services.reports import export_csv

    public = {"patient": {"name": "=Evil"}, "inputs": {"x_mm": -3.5}}
    back = _load_csv(export_csv(public).encode())
    assert back["patient"]["name"] == "=Evil" and back["inputs"]["x_mm"] == -3.5


def test_batch_csv_output_escapes_text_cells() -> None:
    from app.services import batch

    head = ",".join(["identifier", *[k for k in HIP_A]])
    body = ",".join(["=cmd|' /C calc'!A0", *[str(v) for v in HIP_A.values()]])
    run = batch.run_batch(batch.read_table(f"{head}\n{body}\n".encode(), "x.csv"))
    out = list(csv.reader(io.StringIO(batch.write_csv(run).decode())))
    cells = [c for row in out[1:] for c in row]
    assert "'=cmd|' /C calc'!A0" in cells
    assert not any(c.startswith(("=", "+", "@")) for c in cells)


# --- WeasyPrint ------------------------------------------------------------------------


def test_report_pdf_fetches_only_static_files(caplog: pytest.LogCaptureFixture,
                                              tmp_path: Path) -> None:
    from app.services.reports import html_to_pdf, restricted_url_fetcher

    hits: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            hits.append(self.path)
            self.send_response(200)
            self.end_headers()

        def log_message(self, *args: Any) -> None:
            pass

    srv = http.server.HTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    secret = tmp_path / "secret.css"
    secret.write_text("p { color: red }")
    html = (f'<link rel="stylesheet" href="file://{secret}">'
            '<img src="file:///etc/passwd"><img src="../../../../../etc/passwd">'
            f'<img src="http://127.0.0.1:{srv.server_port}/ssrf.png">'
            f'<img src="http://127.0.0.1:{srv.server_port}/static/favicon.svg">'
            '<img src="static/favicon.svg"><p>report</p>')
    try:
        with caplog.at_level(logging.WARNING, logger="weasyprint"):
            pdf = html_to_pdf(html, base_dir=ROOT)
    finally:
        srv.shutdown()
    assert pdf.startswith(b"%PDF")
    assert hits == []  # no HTTP request left the renderer
    text = caplog.text
    assert "/etc/passwd" in text and "ssrf.png" in text and str(secret) in text
    assert (ROOT / "static" / "favicon.svg").as_uri() not in text  # our own file is read
    fetch = restricted_url_fetcher(ROOT / "static")
    assert fetch("data:text/plain,ok").read() == b"ok"
    assert fetch((ROOT / "static" / "favicon.svg").as_uri()).read()
    for bad in ("file:///etc/passwd", "http://example.com/", "ftp://example.com/x",
                (ROOT / "static" / ".." / "pyproject.toml").as_uri()):
        with pytest.raises(ValueError):
            fetch(bad)


# --- file permissions ------------------------------------------------------------------


def _mode(p: Path) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_database_and_key_files_are_private(tmp_path: Path) -> None:
    from sqlalchemy import text

    from app.core.config import Settings
    from app.core.db import Database

    old = os.umask(0o022)
    try:
        data = tmp_path / "data"
        db = Database(f"sqlite:///{data / 'hipstress.db'}")
        db.migrate()
        with db.engine.begin() as conn:
            conn.execute(text("CREATE TABLE IF NOT EXISTS t (x INTEGER)"))
            conn.execute(text("INSERT INTO t VALUES (1)"))
            files = [p for p in data.iterdir() if p.name.startswith("hipstress.db")]
            assert {p.name for p in files} >= {"hipstress.db", "hipstress.db-wal",
                                               "hipstress.db-shm"}
            for p in files:
                assert _mode(p) == 0o600, (p.name, oct(_mode(p)))
        db.dispose()
        assert _mode(data) == 0o700
        keydir = tmp_path / "keys"
        Settings(data_dir=keydir, secret_key=None,
                 environment="development").resolved_secret_key()
        assert _mode(keydir) == 0o700 and _mode(keydir / "secret_key") == 0o600
    finally:
        os.umask(old)


def test_existing_database_file_is_tightened(tmp_path: Path) -> None:
    from app.core.db import Database

    path = tmp_path / "old.db"
    path.touch(mode=0o644)
    os.chmod(path, 0o644)
    Database(f"sqlite:///{path}").dispose()
    assert _mode(path) == 0o600
