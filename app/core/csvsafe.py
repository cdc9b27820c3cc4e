"""CSV cells that spreadsheets do not evaluate (CSV/formula injection).

A cell starting with ``=``, ``+``, ``-``, ``@`` (or a tab / carriage return, which some
programs strip before parsing) is read by Excel and LibreOffice as a formula; a patient
name such as ``=HYPERLINK(...)`` would then run when a clinician opens an export. Such
text gets a leading ``'`` (OWASP's advice), which spreadsheets show as plain text.
Numbers are written as they are, so a negative value stays a number.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

__all__ = ["csv_cell", "csv_uncell", "FORMULA_START"]

#: First characters that make a spreadsheet read a cell as a formula.
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
_PLAIN_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def csv_cell(value: object, *, keep_numbers: bool = False) -> str:
    """``value`` as a CSV cell no spreadsheet evaluates.

    Parameters
    ----------
    value : object
        ``None`` (empty cell), a datetime (UTC, ISO 8601 with ``Z``), a number (as
        ``str``, i.e. ``repr`` for floats: full precision) or text.

    Returns
    -------
    str
        The cell; text starting like a formula is prefixed with ``'``.
    """
    if value is None:
        return ""
    if isinstance(value, datetime):
        return value.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    text = str(value)
    if isinstance(value, str) and text.startswith(FORMULA_START):
        if keep_numbers and _PLAIN_NUMBER.fullmatch(text):
            return text
        return "'" + text
    return text


def csv_uncell(text: str) -> str:
    """The inverse of :func:`csv_cell` for text: drops the ``'`` it added, so that an
    exported file imports back to the same values."""
    if text.startswith("'") and text[1:].startswith(FORMULA_START):
        return text[1:]
    return text
