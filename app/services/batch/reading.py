"""Reading a batch file: CSV or XLSX bytes to a :class:`Table` (header checked, blank
rows skipped, at most :data:`~app.services.batch.columns.MAX_ROWS` rows)."""

from __future__ import annotations

import csv
import io
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from app.services.batch.columns import (
    _KNOWN,
    MAX_BYTES,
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


def _table(raw_rows: Iterator[Sequence[Any]]) -> Table:
    header: list[str] | None = None
    rows: list[tuple[int, list[Any]]] = []
    for number, cells in enumerate(raw_rows, start=1):
        if all(_blank(c) for c in cells):
            continue
        if header is None:
            header = ["" if c is None else str(c).strip() for c in cells]
            continue
        if len(rows) >= MAX_ROWS:
            raise BatchFileError(f"the file has more than {MAX_ROWS:,} data rows; "
                                 "split it into smaller files")
        rows.append((number, list(cells)))
    if header is None:
        raise BatchFileError("the file is empty: a header row and one row per hip expected")
    columns = [h.lower() if h.lower() in _KNOWN else h for h in header]
    named = [c for c in columns if c]
    dup = sorted({c for c in named if named.count(c) > 1})
    if dup:
        raise BatchFileError(f"column {dup[0]!r} appears more than once in the header")
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise BatchFileError(
            f"the header has no column {', '.join(missing)}; required: {', '.join(REQUIRED)}"
            f" (optional: identifier, group, {', '.join(OPTIONAL)}); found: "
            f"{', '.join(named) or 'none'}")
    if not rows:
        raise BatchFileError("the file has a header but no data rows")
    return Table(columns, rows)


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
        return _table(csv.reader(io.StringIO(text, newline=""), delimiter=delimiter))
    except csv.Error as exc:
        raise BatchFileError(f"the CSV file cannot be read: {exc}") from exc


def _read_xlsx(data: bytes) -> Table:
    from python_calamine import CalamineWorkbook

    try:
        wb = CalamineWorkbook.from_filelike(io.BytesIO(data))
        # skip_empty_area=False: row numbers stay those of the sheet; empty cells are ""
        rows = wb.get_sheet_by_index(0).to_python(skip_empty_area=False)
    except Exception as exc:  # noqa: BLE001 - any failure: not a workbook we can read
        raise BatchFileError(f"the XLSX workbook cannot be read ({type(exc).__name__})") \
            from exc
    return _table(iter(rows))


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
