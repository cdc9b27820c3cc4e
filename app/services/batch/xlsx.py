"""Reading the first sheet of an XLSX workbook row by row, within fixed bounds.

An XLSX file is a ZIP archive of XML parts; 270 kB of it can expand to a 256 MiB cell
(deflate reaches about 1000:1). So nothing is expanded before the ZIP directory has been
checked (number of parts, each part's and the total uncompressed size), and the sheet
is then parsed as a stream (expat fed 64 KiB at a time, no tree kept): a cell longer
than :data:`MAX_CELL_CHARS`, a row wider than :data:`MAX_COLUMNS`, more than
:data:`MAX_ROWS` rows or :data:`MAX_CELLS` cells stop the reading at once with a
:class:`BatchFileError` naming the limit. The bytes actually inflated are counted too, so
a directory that under-states a size gains nothing.

Cell values as the batch reader expects them: numbers as float, text as str, booleans as
bool, date-formatted numbers as :class:`datetime.datetime` (not numbers for the batch).
"""

from __future__ import annotations

import io
import re
import zipfile
from collections.abc import Callable, Iterator
from datetime import datetime, timedelta
from typing import IO, Any
from xml.parsers import expat

from app.services.batch.columns import (
    MAX_CELL_CHARS,
    MAX_CELLS,
    MAX_COLUMNS,
    MAX_ROWS,
    BatchFileError,
)

__all__ = ["iter_xlsx_rows", "MAX_PARTS", "MAX_PART_BYTES", "MAX_TOTAL_BYTES",
           "MAX_SHARED_STRINGS"]

#: Most parts (files) of the archive; a workbook of one sheet has about a dozen.
MAX_PARTS = 1000
#: Largest uncompressed part [bytes]: 100,000 rows of 12 numbers are about 50 MB of XML.
MAX_PART_BYTES = 96 * 1024 * 1024
#: Largest uncompressed archive [bytes].
MAX_TOTAL_BYTES = 160 * 1024 * 1024
#: Most shared strings (distinct texts of the workbook).
MAX_SHARED_STRINGS = 500_000
#: Longest run of bytes without a '<' or '>' (a cell of 32,767 characters is at most
#: ~164 kB of escaped UTF-8): bounds what expat must buffer for one token.
_MAX_RUN = 1024 * 1024
_CHUNK = 64 * 1024
# Built-in number formats that show a date or a time (ECMA-376 §18.8.30).
_DATE_FORMATS = frozenset({14, 15, 16, 17, 18, 19, 20, 21, 22, 45, 46, 47})
_DATE_CODE = re.compile(r"[dmyhs]")
_QUOTED = re.compile(r'"[^"]*"|\[[^\]]*\]|\\.')


def _mib(n: int) -> str:
    return f"{n / 2**20:g} MiB"


def _check_directory(zf: zipfile.ZipFile) -> None:
    infos = zf.infolist()
    if len(infos) > MAX_PARTS:
        raise BatchFileError(f"the XLSX workbook has {len(infos):,} parts; at most "
                             f"{MAX_PARTS:,} are read")
    total = 0
    for info in infos:
        if info.file_size > MAX_PART_BYTES:
            raise BatchFileError(
                f"the XLSX workbook expands to more than {_mib(MAX_PART_BYTES)} in one part "
                f"({info.filename[:80]}); split the table into smaller files")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise BatchFileError(f"the XLSX workbook expands to more than "
                             f"{_mib(MAX_TOTAL_BYTES)}; split the table into smaller files")


def _local(name: str) -> str:
    return name.rsplit(" ", 1)[-1]  # "namespace local" from expat, or just "local"


def _attr(attrs: dict[str, str], name: str) -> str | None:
    for k, v in attrs.items():
        if _local(k) == name:
            return v
    return None


def _feed(zf: zipfile.ZipFile, name: str, parser: Any) -> None:
    """Stream part ``name`` into ``parser``, counting the inflated bytes."""
    inflated = 0
    run = 0
    try:
        with zf.open(name) as fh:
            stream: IO[bytes] = fh
            while chunk := stream.read(_CHUNK):
                inflated += len(chunk)
                if inflated > MAX_PART_BYTES:
                    raise BatchFileError(f"the XLSX workbook expands to more than "
                                         f"{_mib(MAX_PART_BYTES)} in one part")
                first = min((i for i in (chunk.find(b"<"), chunk.find(b">")) if i >= 0),
                            default=-1)
                if first < 0:
                    run += len(chunk)
                else:
                    run += first
                    if run <= _MAX_RUN:
                        run = len(chunk) - 1 - max(chunk.rfind(b"<"), chunk.rfind(b">"))
                if run > _MAX_RUN:
                    raise BatchFileError(f"the XLSX sheet holds a cell longer than "
                                         f"{MAX_CELL_CHARS:,} characters")
                parser.Parse(chunk, False)
            parser.Parse(b"", True)
    except expat.ExpatError as exc:
        raise BatchFileError(f"the XLSX workbook cannot be read (damaged XML in {name[:80]}:"
                             f" {expat.ErrorString(exc.code)})") from None
    except (zipfile.BadZipFile, EOFError, OSError, NotImplementedError) as exc:
        raise BatchFileError(f"the XLSX workbook cannot be read ({type(exc).__name__})") \
            from None


class _Text:
    """Text collected from character data, refused beyond :data:`MAX_CELL_CHARS`."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.size = 0

    def add(self, data: str) -> None:
        self.size += len(data)
        if self.size > MAX_CELL_CHARS:
            raise BatchFileError(f"a cell of the XLSX sheet is longer than "
                                 f"{MAX_CELL_CHARS:,} characters (Excel's own limit)")
        self.parts.append(data)

    def take(self) -> str:
        s = "".join(self.parts)
        self.parts, self.size = [], 0
        return s


def _parser(start: Callable[[str, dict[str, str]], None], end: Callable[[str], None],
            text: Callable[[str], None], *, namespaces: bool = True) -> Any:
    p = expat.ParserCreate(namespace_separator=" ") if namespaces else expat.ParserCreate()
    p.StartElementHandler = start
    p.EndElementHandler = end
    p.CharacterDataHandler = text
    p.buffer_text = False
    return p


def _shared_strings(zf: zipfile.ZipFile, name: str) -> list[str]:
    strings: list[str] = []
    buf = _Text()
    state = {"si": False, "t": False, "skip": 0}

    def start(tag: str, attrs: dict[str, str]) -> None:
        t = _local(tag)
        if t == "si":
            state["si"] = True
        elif t in ("rPh", "phoneticPr"):
            state["skip"] += 1  # phonetic guides are not the cell's text
        elif t == "t" and state["si"] and not state["skip"]:
            state["t"] = True

    def end(tag: str) -> None:
        t = _local(tag)
        if t == "t":
            state["t"] = False
        elif t in ("rPh", "phoneticPr"):
            state["skip"] -= 1
        elif t == "si":
            state["si"] = False
            if len(strings) >= MAX_SHARED_STRINGS:
                raise BatchFileError(f"the XLSX workbook has more than "
                                     f"{MAX_SHARED_STRINGS:,} distinct texts")
            strings.append(buf.take())

    def text(data: str) -> None:
        if state["t"]:
            buf.add(data)

    _feed(zf, name, _parser(start, end, text))
    return strings


def _date_styles(zf: zipfile.ZipFile, name: str) -> list[bool]:
    """Per cell style index: whether its number format shows a date or time."""
    custom: dict[int, bool] = {}
    styles: list[bool] = []
    depth = {"xfs": False}

    def start(tag: str, attrs: dict[str, str]) -> None:
        t = _local(tag)
        if t == "numFmt":
            code = _QUOTED.sub("", (_attr(attrs, "formatCode") or "").lower())
            fid = _attr(attrs, "numFmtId") or ""
            if fid.isdigit():
                custom[int(fid)] = bool(_DATE_CODE.search(code))
        elif t == "cellXfs":
            depth["xfs"] = True
        elif t == "xf" and depth["xfs"]:
            fid = _attr(attrs, "numFmtId") or "0"
            n = int(fid) if fid.isdigit() and len(fid) < 6 else 0
            styles.append(custom.get(n, n in _DATE_FORMATS))
            if len(styles) > 65_536:
                raise BatchFileError("the XLSX workbook has more than 65,536 cell styles")

    def end(tag: str) -> None:
        if _local(tag) == "cellXfs":
            depth["xfs"] = False

    _feed(zf, name, _parser(start, end, lambda data: None))
    return styles


def _first_sheet(zf: zipfile.ZipFile, names: set[str]) -> tuple[str, bool]:
    """The part of the workbook's first sheet and whether dates count from 1904."""
    first: dict[str, str | None] = {"rid": None}
    date1904 = {"on": False}
    targets: dict[str, str] = {}

    def wb_start(tag: str, attrs: dict[str, str]) -> None:
        t = _local(tag)
        if t == "sheet" and first["rid"] is None:
            first["rid"] = _attr(attrs, "id") or ""
        elif t == "workbookPr":
            date1904["on"] = (_attr(attrs, "date1904") or "").lower() in ("1", "true")

    def rel_start(tag: str, attrs: dict[str, str]) -> None:
        if _local(tag) == "Relationship":
            targets[attrs.get("Id", "")] = attrs.get("Target", "")

    if "xl/workbook.xml" in names:
        _feed(zf, "xl/workbook.xml", _parser(wb_start, lambda t: None, lambda d: None))
    if "xl/_rels/workbook.xml.rels" in names:
        _feed(zf, "xl/_rels/workbook.xml.rels",
              _parser(rel_start, lambda t: None, lambda d: None))
    target = targets.get(first["rid"] or "", "")
    path = target.lstrip("/") if target.startswith("/") else f"xl/{target}"
    if path in names:
        return path, date1904["on"]
    sheets = sorted(n for n in names if re.fullmatch(r"xl/worksheets/sheet\d+\.xml", n))
    if not sheets:
        raise BatchFileError("the XLSX workbook has no worksheet")
    return sheets[0], date1904["on"]


_COLUMNS: dict[str, int] = {}


def _column_index(ref: str | None, fallback: int) -> int:
    """The 0-based column of a cell reference (``"AB12"`` → 27), else ``fallback``."""
    letters = (ref or "").rstrip("0123456789")
    n = _COLUMNS.get(letters)
    if n is not None:
        return n
    if not letters or len(letters) > 3 or not letters.isascii() or not letters.isupper():
        return fallback
    n = 0
    for ch in letters:
        n = n * 26 + ord(ch) - 64
    _COLUMNS[letters] = n - 1
    return n - 1


class _Sheet:
    """Expat handlers turning ``<row>``/``<c>`` elements into rows of cell values (a
    parser without namespace processing: a prefix such as ``x:`` is cut off; the
    handlers run once per element of up to 2,000,000 cells, hence kept lean)."""

    def __init__(self, shared: list[str], dates: list[bool], date1904: bool) -> None:
        self.shared, self.dates = shared, dates
        self.epoch = datetime(1904, 1, 1) if date1904 else datetime(1899, 12, 30)
        self.rows: list[tuple[int, list[Any]]] = []
        self.row: list[Any] | None = None
        self.row_number = 0
        self.cells = 0
        self.in_cell = False
        self.col, self.kind = 0, "n"
        self.style: str | None = None
        self.parts: list[str] = []
        self.size = 0
        self.collect = False
        self.inline = False

    def start(self, tag: str, attrs: dict[str, str]) -> None:
        t = tag[tag.find(":") + 1:]
        if t == "c":
            if self.row is None:
                return
            col = _column_index(attrs.get("r"), len(self.row))
            if col >= MAX_COLUMNS:
                raise BatchFileError(f"the sheet has more than {MAX_COLUMNS:,} columns")
            self.in_cell, self.col = True, col
            self.kind, self.style = attrs.get("t") or "n", attrs.get("s")
        elif t == "v":
            self.collect, self.inline = self.in_cell, False
        elif t == "row":
            r = attrs.get("r") or ""
            self.row_number = int(r) if r.isdigit() and len(r) < 9 else self.row_number + 1
            self.row = []
        elif t == "is":
            self.inline = self.in_cell
        elif t == "t":
            self.collect = self.inline
        elif t in ("rPh", "f"):
            self.collect = False

    def end(self, tag: str) -> None:
        t = tag[tag.find(":") + 1:]
        if t == "c":
            if self.in_cell and self.row is not None:
                raw = "".join(self.parts)
                self.parts, self.size = [], 0
                value = self._value(self.kind, self.style, raw)
                if value is not None:
                    row, col = self.row, self.col
                    if col >= len(row):
                        row.extend([None] * (col + 1 - len(row)))
                    row[col] = value
            self.in_cell = self.collect = self.inline = False
        elif t in ("v", "t"):
            self.collect = False
        elif t == "row" and self.row is not None:
            if self.row:
                self.cells += len(self.row)
                if len(self.rows) > MAX_ROWS:  # the header and MAX_ROWS rows are allowed
                    raise BatchFileError(f"the file has more than {MAX_ROWS:,} data rows; "
                                         "split it into smaller files")
                if self.cells > MAX_CELLS:
                    raise BatchFileError(f"the sheet has more than {MAX_CELLS:,} cells; "
                                         "split it into smaller files")
                self.rows.append((self.row_number, self.row))
            self.row = None

    def data(self, data: str) -> None:
        if self.collect:
            self.size += len(data)
            if self.size > MAX_CELL_CHARS:
                raise BatchFileError(f"a cell of the XLSX sheet is longer than "
                                     f"{MAX_CELL_CHARS:,} characters (Excel's own limit)")
            self.parts.append(data)

    def _value(self, kind: str, s: str | None, raw: str) -> Any:
        if kind == "s":
            i = int(raw) if raw.strip().isdigit() and len(raw) < 12 else -1
            return self.shared[i] if 0 <= i < len(self.shared) else None
        if kind in ("inlineStr", "str", "e"):
            return raw
        if kind == "b":
            return raw.strip() == "1"
        if not raw.strip():
            return None
        try:
            v = float(raw)
        except ValueError:
            return raw
        if s is not None and s.isdigit() and len(s) < 6 and int(s) < len(self.dates) \
                and self.dates[int(s)] and 0 <= v < 2_958_466:
            return self.epoch + timedelta(milliseconds=round(v * 86_400_000))
        return v


def iter_xlsx_rows(data: bytes) -> Iterator[tuple[int, list[Any]]]:
    """The rows of the first sheet of ``data`` as ``(row number, cells)`` (empty rows
    left out), read within the bounds above.

    Raises
    ------
    BatchFileError
        Not a readable workbook, or past one of the bounds (the message names it).
    """
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise BatchFileError(f"the XLSX workbook cannot be read ({type(exc).__name__})") \
            from None
    with zf:
        _check_directory(zf)
        names = set(zf.namelist())
        sheet, date1904 = _first_sheet(zf, names)
        shared = (_shared_strings(zf, "xl/sharedStrings.xml")
                  if "xl/sharedStrings.xml" in names else [])
        dates = _date_styles(zf, "xl/styles.xml") if "xl/styles.xml" in names else []
        handler = _Sheet(shared, dates, date1904)
        # Rows are kept as they come: the table needs them all; the bounds above keep
        # them to at most MAX_CELLS short cells.
        _feed(zf, sheet, _parser(handler.start, handler.end, handler.data,
                                 namespaces=False))
    yield from handler.rows
