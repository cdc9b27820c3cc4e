"""Structured (JSON lines) logging without patient data.

Requests are logged with the route *template* (``/api/v1/patients/{patient_id}``), never
the raw path or query string, which may hold an MRN or a name; bodies are never logged.

Database errors are the other way personal data reaches a log: SQLAlchemy appends the
statement's ``[parameters: ...]`` (hidden at the source: ``hide_parameters=True`` on every
engine, :class:`app.core.db.Database`), and PostgreSQL's messages quote the values that
broke a constraint (``DETAIL:  Key (identifier)=(MRN-1) already exists``, ``Failing row
contains (...)``). :func:`scrub` removes both from every message and traceback, whoever
logs them (our handlers, uvicorn, libraries).

The PDF libraries are the third way: WeasyPrint logs every character its fonts lack
(``.notdef glyph rendered for Unicode string unsupported by fonts: "김" (U+AE40)``), so a
patient's name would reach the log one letter at a time. :class:`LibraryTextFilter`
removes the text from such records of ``weasyprint`` and ``fontTools``.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import time
import uuid
from datetime import UTC, datetime
from typing import Any

__all__ = ["configure_logging", "JsonFormatter", "LibraryTextFilter", "PlainFormatter",
           "RequestLogMiddleware", "scrub"]

_STD = set(vars(logging.makeLogRecord({})).keys()) | {"message", "asctime", "color_message"}


#: Parts of database error messages that quote stored values: SQLAlchemy's parameter
#: list, PostgreSQL's DETAIL line (e.g. the duplicate key) and any line that quotes
#: a row. Each is replaced by a marker saying it was removed.
_VALUE_CARRIERS = [
    (re.compile(r"\[parameters: .*?\](?=\n|$)", re.S), "[parameters removed]"),
    (re.compile(r"^(\s*DETAIL:).*$", re.M), r"\1 [removed: may quote values]"),
    (re.compile(r"Failing row contains \(.*?\)(?=\.?\s*(\n|$))", re.S),
     "Failing row contains (removed)"),
    (re.compile(r"(Key \([^)]*\)=)\(.*?\)(?= already exists| is not present| "
                r"conflicts)"), r"\1(removed)"),
]


def scrub(text: str) -> str:
    """``text`` without the values database errors quote (see the module docstring).

    Parameters
    ----------
    text : str
        A log message or formatted traceback.

    Returns
    -------
    str
        The same text with parameter lists, ``DETAIL:`` lines and quoted rows or keys
        replaced by markers.
    """
    if "parameters:" not in text and "DETAIL:" not in text and "Failing row" not in text \
            and "Key (" not in text:
        return text  # the common case costs one scan
    for pattern, repl in _VALUE_CARRIERS:
        text = pattern.sub(repl, text)
    return text


#: Loggers of the libraries that lay out and subset a document's text.
_TEXT_LIBRARIES = ("weasyprint", "fontTools")
_CODE_POINT = re.compile(r"U\+[0-9A-Fa-f]{4,6}")


class LibraryTextFilter(logging.Filter):
    """Records of :data:`_TEXT_LIBRARIES` without the document text they quote.

    A record whose message holds a non-ASCII character or a code point (``U+AE40``) is
    about the document's text: it is kept as its template alone, every argument replaced
    by ``...`` (the kind of problem stays visible, the characters do not); an identical
    message again within :attr:`REPEAT_SECONDS` is dropped (one name of 16 missing
    letters is one line, not 16). Records of other loggers pass unchanged.
    """

    REPEAT_SECONDS = 60.0

    def __init__(self) -> None:
        super().__init__()
        self._last: dict[str, float] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.name.startswith(_TEXT_LIBRARIES):
            return True
        try:
            text = record.getMessage()
        except Exception:  # noqa: BLE001 - a bad format string: keep no arguments
            text = "\x80"
        if text.isascii() and not _CODE_POINT.search(text):
            return True
        template = str(record.msg).encode("ascii", "replace").decode()
        if record.args:
            template = re.sub(r"%[-#0 +]*\d*(?:\.\d+)?[sdifrxXeEgGc]", "...", template)
        record.msg = _CODE_POINT.sub("U+...", template)
        record.args = None
        now = time.monotonic()
        if now - self._last.get(record.msg, -self.REPEAT_SECONDS) < self.REPEAT_SECONDS:
            return False
        if len(self._last) > 256:
            self._last.clear()
        self._last[record.msg] = now
        return True


#: On WeasyPrint's own logger too (a filter of a logger sees the records logged to it),
#: so that the text stays out under any logging set-up (``uvicorn app.main:app`` with a
#: log config of its own), not only under :func:`configure_logging`'s handler.
logging.getLogger("weasyprint").addFilter(LibraryTextFilter())


class PlainFormatter(logging.Formatter):
    """Human-readable lines, scrubbed like :class:`JsonFormatter`."""

    def format(self, record: logging.LogRecord) -> str:
        return scrub(super().format(record))


class JsonFormatter(logging.Formatter):
    """One JSON object per line: ``ts``, ``level``, ``logger``, ``msg`` and extras (the
    message and traceback passed through :func:`scrub`)."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": scrub(record.getMessage()),
        }
        for k, v in vars(record).items():
            if k not in _STD and not k.startswith("_"):
                out[k] = v
        if record.exc_info:
            out["exc"] = scrub(self.formatException(record.exc_info))
        return json.dumps(out, default=str, ensure_ascii=False)


def configure_logging(level: str = "INFO", *, json_lines: bool = True) -> None:
    """Send every log record to stderr, as JSON lines (or plain text for humans)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if json_lines else PlainFormatter(
        "%(asctime)s %(levelname)s %(name)s: %(message)s"))
    handler.addFilter(LibraryTextFilter())  # on the handler: it sees every sub-logger
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    for name in ("uvicorn", "uvicorn.error"):
        lg = logging.getLogger(name)
        lg.handlers[:] = []
        lg.propagate = True
    # Libraries that narrate their work at INFO (migrations, each PDF's layout steps and
    # font subsetting) would drown the request log.
    for name in ("alembic", "weasyprint", "fontTools"):
        logging.getLogger(name).setLevel(logging.WARNING)
    # uvicorn's access log prints the full path with the query string: replaced below.
    logging.getLogger("uvicorn.access").disabled = True


_log = logging.getLogger("hipstress.request")


class RequestLogMiddleware:
    """Pure ASGI middleware: one ``request`` log line per HTTP request, with method, route
    template, status, duration [ms], user id and a request id (also sent back as
    ``X-Request-ID``)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        rid = uuid.uuid4().hex[:16]
        status = 500

        async def send_wrapper(message: Any) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message.setdefault("headers", []).append((b"x-request-id", rid.encode()))
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            template = getattr(route, "path", None) or "<unmatched>"
            state = scope.get("state") or {}
            _log.info(
                "request",
                extra={
                    "request_id": rid,
                    "method": scope.get("method"),
                    "route": template,
                    "status": status,
                    "duration_ms": round((time.perf_counter() - start) * 1e3, 2),
                    "user_id": state.get("user_id"),
                },
            )
