"""Reading a batch file: CSV or XLSX bytes to a :class:`Table` (header checked, blank
rows skipped, at most :data:`~app.services.batch.columns.MAX_ROWS` rows,
:data:`~app.services.batch.columns.MAX_COLUMNS` columns and
:data:`~app.services.batch.columns.MAX_CELLS` cells of at most
:data:`~app.services.batch.columns.MAX_CELL_CHARS` characters). Every step is linear in
the size of the file; XLSX is read as a bounded stream (:mod:`~app.services.batch.xlsx`)."""

from __future__ import annotations

import csv
import io
import zipfile
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from app.services.batch.columns import (
    _KNOWN,
    MAX_BYTES,
    MAX_CELL_CHARS,
    MAX_CELLS,
    MAX_COLUMNS,
    MAX_ROWS,
    OPTIONAL,
    REQUIRED,
    BatchFileError,
)


@dataclass
class Table:
    """A table as read: column names and data rows with their spreadsheet row numbers.

    Attributes
    ----------
    columns : list of str
        Header names (known names lower-cased).
    rows : list of (int, list)
        ``(row number in the file, first line = 1; cells)``; a cell is a str, a number
        or None.
    """

    columns: list[str]
    rows: list[tuple[int, list[Any]]]


def _blank(cell: Any) -> bool:
    return cell is None or (isinstance(cell, str) and not cell.strip())


def shorten(text: Any, limit: int = 40) -> str:
    """``text`` for a message: at most ``limit`` characters (a cell may hold 32,767)."""
    s = str(text)
    return s if len(s) <= limit else s[:limit] + "…"


def _names(names: list[str], most: int = 20) -> str:
    shown = ", ".join(shorten(n) for n in names[:most])
    return shown + (f" and {len(names) - most:,} more" if len(names) > most else "")


def _header(cells: Sequence[Any]) -> list[str]:
    header = ["" if c is None else str(c).strip() for c in cells]
    columns = [h.lower() if h.lower() in _KNOWN else h for h in header]
    named = [c for c in columns if c]
    # Counted in one pass: a header of many columns must not cost their square.
    dup = sorted(c for c, n in Counter(named).items() if n > 1)
    if dup:
        raise BatchFileError(f"column {shorten(dup[0])!r} appears more than once in the "
                             "header")
    missing = [c for c in REQUIRED if c not in set(columns)]
    if missing:
        raise BatchFileError(
            f"the header has no column {', '.join(missing)}; required: {', '.join(REQUIRED)}"
            f" (optional: identifier, group, {', '.join(OPTIONAL)}); found: "
            f"{_names(named) or 'none'}")
    return columns


def _table(raw_rows: Iterable[tuple[int, Sequence[Any]]]) -> Table:
    """The table of ``(row number, cells)`` pairs: the first non-blank row is the
    header; at most :data:`MAX_ROWS` rows, :data:`MAX_COLUMNS` columns and
    :data:`MAX_CELLS` cells."""
    columns: list[str] | None = None
    rows: list[tuple[int, list[Any]]] = []
    cells_seen = 0
    for number, cells in raw_rows:
        if len(cells) > MAX_COLUMNS:
            raise BatchFileError(f"row {number} has {len(cells):,} columns; at most "
                                 f"{MAX_COLUMNS:,} are read")
        if all(_blank(c) for c in cells):
            continue
        if columns is None:
            columns = _header(cells)
            continue
        if len(rows) >= MAX_ROWS:
            raise BatchFileError(f"the file has more than {MAX_ROWS:,} data rows; "
                                 "split it into smaller files")
        cells_seen += len(cells)
        if cells_seen > MAX_CELLS:
            raise BatchFileError(f"the file has more than {MAX_CELLS:,} cells; split it "
                                 "into smaller files")
        rows.append((number, list(cells)))
    if columns is None:
        raise BatchFileError("the file is empty: a header row and one row per hip expected")
    if not rows:
        raise BatchFileError("the file has a header but no data rows")
    return Table(columns, rows)


def _csv_rows(reader: Iterator[list[str]]) -> Iterator[tuple[int, list[str]]]:
    """Rows of a CSV reader, numbered by record, trailing empty cells dropped, each cell
    checked against :data:`MAX_CELL_CHARS`."""
    for number, cells in enumerate(reader, start=1):
        while cells and cells[-1] == "":
            cells.pop()
        if cells and max(map(len, cells)) > MAX_CELL_CHARS:
            raise BatchFileError(f"row {number} holds a cell longer than "
                                 f"{MAX_CELL_CHARS:,} characters")
        yield number, cells


def _read_csv(data: bytes) -> Table:
    if b"\x00" in data[:4096]:
        raise BatchFileError("the file is neither CSV text nor an XLSX workbook")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        try:
            text = data.decode("cp1252")  # CSV saved by Excel on Windows
        except UnicodeDecodeError as exc:
            raise BatchFileError("the CSV file is neither UTF-8 nor Windows-1252 text") \
                from exc
    first = text.lstrip().split("\n", 1)[0]
    # Excel writes ';' where the decimal separator is a comma; tabs from copy-paste.
    delimiter = max((",", ";", "\t"), key=first.count)
    try:
        return _table(_csv_rows(csv.reader(io.StringIO(text, newline=""),
                                           delimiter=delimiter)))
    except csv.Error as exc:
        if "field limit" in str(exc):  # the csv module's own bound (131,072 characters)
            raise BatchFileError(f"the CSV file holds a cell longer than "
                                 f"{MAX_CELL_CHARS:,} characters") from None
        raise BatchFileError(f"the CSV file cannot be read: {shorten(exc, 200)}") from None


def _read_xlsx(data: bytes) -> Table:
    from app.services.batch.xlsx import iter_xlsx_rows

    return _table(iter_xlsx_rows(data))


def read_table(data: bytes, filename: str = "") -> Table:
    """Read a CSV (``,``, ``;`` or tab separated; UTF-8 or Windows-1252) or XLSX (first
    sheet) table.

    Parameters
    ----------
    data : bytes
        File content (at most :data:`MAX_BYTES`).
    filename : str, optional
        Used only to name the expected format in messages; the format is recognised
        from the content.

    Raises
    ------
    BatchFileError
        Too large, unreadable, no header, a required column missing, no data rows, more
        than :data:`MAX_ROWS` rows.
    """
    if len(data) > MAX_BYTES:
        raise BatchFileError(f"the file is larger than {MAX_BYTES // (1024 * 1024)} MB")
    if not data.strip():
        raise BatchFileError("the file is empty: a header row and one row per hip expected")
    if data[:4] == b"\xd0\xcf\x11\xe0":
        raise BatchFileError("old Excel files (.xls) are not read: save the sheet as XLSX "
                             "or CSV")
    if data[:4] == b"PK\x03\x04" or filename.lower().endswith(".xlsx"):
        if not zipfile.is_zipfile(io.BytesIO(data)):
            raise BatchFileError("the XLSX workbook cannot be read (not a ZIP archive)")
        return _read_xlsx(data)
    return _read_csv(data)
