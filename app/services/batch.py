"""Batch runs: a series of hips from a CSV or XLSX table, one output row per input row.

Shared by the ``/batch`` page and ``hipstress batch``. A bad row (text in a number
column, a value out of range, a missing value, a hip outside the model's validity) gets
``status = "error"`` and the message the form and the API give; it never sinks the file.
A file that cannot be read as a table raises :class:`BatchFileError`.

Rows without a necrosis are computed together by :func:`hipmodel.analyse_batch` (bit for
bit the numbers of :func:`hipmodel.analyse_hip`) and read with the same
:func:`hipmodel.indices.read_hip`; rows with a necrosis, and the rare rows the vectorised
model marks invalid (to get the model's own message), go through the one-hip path
:func:`app.services.compute.compute`. Every good row therefore equals
``hipstress analyse --json`` for the same hip.

Input columns (header row first, names case-insensitive): ``identifier`` and ``group``
(optional text), ``l_mm, c_mm, h_mm, z_mm, x_mm, r_mm, ce_deg`` (required), ``weight_kg``
and ``necrosis_theta_deg, necrosis_phi_deg, necrosis_size_deg`` (optional); any further
column is carried through to the output unchanged. Blank rows are skipped.

Output columns: :data:`HEAD_COLUMNS`, :data:`RESULT_COLUMNS`, :data:`READING_COLUMNS`
(``analysis_id, patient_id`` when stored), the file's input columns as read, then the
carried-through columns.
"""

from __future__ import annotations

import csv
import io
import math
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

from app.core.csvsafe import csv_cell
from app.schemas.inputs import HipInputs
from hipmodel import ModelDomainError, analyse_batch
from hipmodel.indices import GRAVITY, read_hip
from hipmodel.validation import PARAMETERS

__all__ = [
    "MAX_ROWS",
    "MAX_BYTES",
    "MAX_STORE_ROWS",
    "REQUIRED",
    "OPTIONAL",
    "RESULT_COLUMNS",
    "HEAD_COLUMNS",
    "BatchFileError",
    "Table",
    "BatchRow",
    "BatchRun",
    "StoreSummary",
    "read_table",
    "run_batch",
    "parse_number",
    "hip_inputs",
    "write_csv",
    "write_xlsx",
    "write_table",
    "store_rows",
]

#: Largest number of data rows of one file.
MAX_ROWS = 100_000
#: Largest file [bytes] (20 MB).
MAX_BYTES = 20 * 1024 * 1024
#: Largest number of rows stored as analyses in one run (each is a database record).
MAX_STORE_ROWS = 10_000

#: Required radiograph parameters [mm, deg].
REQUIRED = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")
#: Optional body mass [kg] and necrotic cap [deg].
OPTIONAL = ("weight_kg", "necrosis_theta_deg", "necrosis_phi_deg", "necrosis_size_deg")
_NECROSIS = OPTIONAL[1:]
_TEXT = ("identifier", "group")
_KNOWN = (*_TEXT, *REQUIRED, *OPTIONAL)
#: Result columns of the output, in order (keys of the JSON contract; ``pmax_mpa`` empty
#: without a body mass).
RESULT_COLUMNS = ("R_bw", "theta_R_deg", "pole_theta_deg", "pmax_bw", "gradient_index_bw",
                  "functional_angle_deg", "pmax_mpa")
#: Leading columns of the output.
HEAD_COLUMNS = ("row", "identifier", "group", "status", "error", "error_field")
#: Columns after the results: the overall reading, which head it describes, and a note
#: (why a necrotic head could not be evaluated, or why a row was not stored).
READING_COLUMNS = ("reading", "basis", "note")

_MM = 1e-3
_CHUNK = 10_000
_STRESS_KEYS = ("pole_theta_deg", "pmax_bw", "gradient_index_bw", "functional_angle_deg",
                "pmax_mpa")


class BatchFileError(Exception):
    """The file cannot be read as a table of hips (message safe to show)."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


# ------------------------------------------------------------------------------ reading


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


# ------------------------------------------------------------------------------ parsing


def _hint(name: str) -> str:
    p = PARAMETERS[name]
    return f"{p.minimum:g} to {p.maximum:g} {p.unit}"


def parse_number(cell: Any) -> float | None:
    """A cell as a number: numbers as they are, text with a decimal point or comma;
    None when it is not a number (booleans and dates are not numbers)."""
    if isinstance(cell, bool):
        return None
    if isinstance(cell, int | float):
        return float(cell)
    if isinstance(cell, str):
        try:
            return float(cell.strip().replace(",", "."))
        except ValueError:
            return None
    return None


# ------------------------------------------------------------------------------ results


@dataclass
class BatchRow:
    """One output row.

    Attributes
    ----------
    row : int
        Row number in the input file (first line = 1: as Excel numbers the rows).
    identifier, group : str or None
    status : str
        ``"ok"`` or ``"error"``.
    error : str or None
        Every message of the row, ``"; "``-separated.
    error_field : str or None
        Field of the first message, or the model's reason code (e.g.
        ``"negative_group_tension"``) for a hip outside the model's validity.
    values : dict
        The :data:`RESULT_COLUMNS` of the hip as it is (with a necrosis: of the necrotic
        head, None where it could not be evaluated).
    reading : str or None
        Overall reading (``normal``, ``borderline``, ``dysplastic``, ``at_risk``,
        ``incomplete``).
    basis : str or None
        ``"intact"`` or ``"necrosis"``: which head the values and the reading describe.
    criteria : dict
        Category of each criterion of the reading (``not_evaluated`` when it was not).
    inputs : dict
        Parsed inputs in the clinician's units (the good ones, also on error rows).
    given : list
        The input cells of the file's input columns, as read.
    extra : list
        The carried-through cells, as read.
    note : str or None
        Why the necrotic head could not be evaluated.
    analysis_id, patient_id : int or None
        Set when the row was stored.
    """

    row: int
    identifier: str | None = None
    group: str | None = None
    status: str = "ok"
    error: str | None = None
    error_field: str | None = None
    values: dict[str, float | None] = field(default_factory=dict)
    reading: str | None = None
    basis: str | None = None
    criteria: dict[str, str] = field(default_factory=dict)
    inputs: dict[str, float] = field(default_factory=dict)
    given: list[Any] = field(default_factory=list)
    extra: list[Any] = field(default_factory=list)
    note: str | None = None
    analysis_id: int | None = None
    patient_id: int | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class BatchRun:
    """The rows of a batch run, the file's input columns and the carried-through ones."""

    rows: list[BatchRow]
    input_columns: list[str]
    extra_columns: list[str]
    stored: bool = False

    @property
    def n_ok(self) -> int:
        return sum(r.ok for r in self.rows)

    @property
    def n_error(self) -> int:
        return len(self.rows) - self.n_ok

    def columns(self) -> list[str]:
        """Output column names."""
        cols = [*HEAD_COLUMNS, *RESULT_COLUMNS, *READING_COLUMNS]
        if self.stored:
            cols += ["analysis_id", "patient_id"]
        return cols + self.input_columns + self.extra_columns

    def records(self) -> Iterator[list[Any]]:
        """Output rows (None for an empty cell)."""
        for r in self.rows:
            rec: list[Any] = [r.row, r.identifier, r.group, r.status, r.error, r.error_field]
            rec += [r.values.get(k) for k in RESULT_COLUMNS]
            rec += [r.reading, r.basis, r.note]
            if self.stored:
                rec += [r.analysis_id, r.patient_id]
            yield rec + r.given + r.extra


def _text(cell: Any) -> str | None:
    if _blank(cell):
        return None
    if isinstance(cell, float) and cell.is_integer():
        return str(int(cell))  # an identifier typed as a number in Excel
    return str(cell).strip()


def hip_inputs(inputs: dict[str, float]) -> HipInputs:
    """The :class:`HipInputs` of a row's parsed inputs (what the form would build)."""
    data: dict[str, Any] = {k: inputs[k] for k in (*REQUIRED, "weight_kg") if k in inputs}
    if all(k in inputs for k in _NECROSIS):
        data["necrosis"] = {"theta_deg": inputs["necrosis_theta_deg"],
                            "phi_deg": inputs["necrosis_phi_deg"],
                            "size_deg": inputs["necrosis_size_deg"]}
    return HipInputs.model_validate(data)


def _one_hip(r: BatchRow) -> None:
    """The one-hip path (necrosis, or a hip the vectorised model marks invalid)."""
    from app.services.compute import compute
    from app.services.readings import summary

    try:
        results = compute(hip_inputs(r.inputs))
    except ModelDomainError as exc:
        r.status, r.error, r.error_field = "error", str(exc), exc.reason
        return
    head = summary(results)
    r.values = {"R_bw": head["R_bw"], "theta_R_deg": head["theta_R_deg"]}
    r.values.update({k: head.get(k) for k in _STRESS_KEYS})
    c = results["classification"]
    r.reading, r.basis = c["overall"], c["basis"]
    r.criteria = {k["name"]: k["category"] for k in c["criteria"]}
    nec = results.get("necrosis_stress")
    if nec is not None and not nec.get("valid"):
        r.note = str(nec.get("message"))


def _column(name: str, cells: list[Any]) -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
    """One input column of a block: values (NaN where not a good number), mask of blank
    cells, and the message of each bad cell by position."""
    p = PARAMETERS[name]
    cells = [None if c == "" else c for c in cells]
    vals: np.ndarray | None = None
    if bool not in set(map(type, cells)):  # numpy would read True as 1
        try:  # numbers and number text in one C loop; None becomes NaN
            vals = np.array(cells, dtype=float)
        except (ValueError, TypeError):  # a decimal comma, text, a date ...: cell by cell
            vals = None
    if vals is None:
        vals = np.array([np.nan if v is None else v
                         for v in map(parse_number, cells)], dtype=float)
    blank = np.zeros(len(cells), dtype=bool)
    messages: dict[int, str] = {}
    for i in np.flatnonzero(~np.isfinite(vals)).tolist():
        cell = cells[i]
        if _blank(cell):
            blank[i] = True
        elif parse_number(cell) is None:
            messages[i] = (f"{name} ({p.label}) must be a number in {p.unit} "
                           f"({_hint(name)}); {str(cell).strip()!r} was given")
        else:
            messages[i] = f"{name} ({p.label}) must be a finite number ({_hint(name)})"
    with np.errstate(invalid="ignore"):
        out = np.isfinite(vals) & ~((vals >= p.minimum) & (vals <= p.maximum))
    for i in np.flatnonzero(out).tolist():
        messages[i] = p.message(float(vals[i]))  # the form's and the API's message
    return vals, blank, messages


def _vectorised(rows: list[BatchRow], cols: dict[str, np.ndarray],
                weight: np.ndarray) -> list[BatchRow]:
    """Force, stress and reading of intact hips at once (``cols``: their inputs);
    returns the rows the model marks invalid (for the one-hip path, which explains
    why)."""
    if not rows:
        return []
    theta_ce = np.radians(cols["ce_deg"])  # == math.radians of compute(), bit for bit
    # The numpy engine: the bits of analyse_hip (the compiled one differs in the last
    # bit of sin/cos), so that a row equals `hipstress analyse --json` exactly.
    b = analyse_batch(cols["l_mm"] * _MM, cols["c_mm"] * _MM, cols["h_mm"] * _MM,
                      cols["z_mm"] * _MM, cols["x_mm"] * _MM, cols["r_mm"] * _MM, theta_ce,
                      engine="numpy")
    weight_n = weight * GRAVITY  # NaN without a body mass
    R = b.force.magnitude.tolist()
    th = np.degrees(b.force.theta_R).tolist()
    pole = np.degrees(b.stress.pole_theta).tolist()
    pmax = b.stress.p_max.tolist()
    gp = b.stress.gradient_index.tolist()
    fa = np.degrees(b.stress.functional_angle).tolist()
    mpa = (b.stress.p_max * weight_n / 1e6).tolist()
    wn = weight_n.tolist()
    ce_read = np.degrees(theta_ce).tolist()  # what analyse_hip hands to the reading
    valid = b.valid.tolist()
    invalid = []
    for i, r in enumerate(rows):
        if not valid[i]:
            invalid.append(r)
            continue
        w = None if math.isnan(wn[i]) else wn[i]
        reading, _ = read_hip(ce_read[i], gp[i], pmax[i], w)
        r.values = {"R_bw": R[i], "theta_R_deg": th[i], "pole_theta_deg": pole[i],
                    "pmax_bw": pmax[i], "gradient_index_bw": gp[i],
                    "functional_angle_deg": fa[i], "pmax_mpa": None if w is None else mpa[i]}
        r.reading, r.basis = reading.overall, reading.basis
        r.criteria = {c.name: c.category for c in reading.criteria}
    return invalid


def _inputs_of(table: Table) -> list[str]:
    """The input columns the file has, in the order of :data:`REQUIRED` + :data:`OPTIONAL`."""
    return [k for k in (*REQUIRED, *OPTIONAL) if k in table.columns]


def _run_chunk(table: Table, chunk: list[tuple[int, list[Any]]]) -> list[BatchRow]:
    index = {c: i for i, c in enumerate(table.columns) if c}
    extra_idx = [i for i, c in enumerate(table.columns) if c and c not in _KNOWN]
    given_idx = [index[k] for k in _inputs_of(table)]
    width = len(table.columns)
    grid = [cells if len(cells) >= width else cells + [None] * (width - len(cells))
            for _, cells in chunk]
    n = len(grid)

    def text(name: str) -> list[str | None]:
        return [_text(g[index[name]]) for g in grid] if name in index else [None] * n

    rows = [BatchRow(number, ident, group) for (number, _), ident, group
            in zip(chunk, text("identifier"), text("group"), strict=True)]
    errors: list[list[tuple[str, str]]] = [[] for _ in range(n)]
    values: dict[str, np.ndarray] = {}
    present: dict[str, np.ndarray] = {}
    for name in (*REQUIRED, *OPTIONAL):
        if name not in index:
            values[name] = np.full(n, np.nan)
            present[name] = np.zeros(n, dtype=bool)
            blank = np.ones(n, dtype=bool)
            messages: dict[int, str] = {}
        else:
            j = index[name]
            values[name], blank, messages = _column(name, [g[j] for g in grid])
            present[name] = ~blank
        for i, m in messages.items():
            errors[i].append((name, m))
        if name in REQUIRED:
            p = PARAMETERS[name]
            for i in np.flatnonzero(blank).tolist():
                errors[i].append((name, f"{name} ({p.label}) is required ({_hint(name)})"))
    given = np.stack([present[k] for k in _NECROSIS])
    partial = given.any(axis=0) & ~given.all(axis=0)
    for i in np.flatnonzero(partial).tolist():
        errors[i] += [(k, f"{k} is missing: give all three necrosis values, or none")
                      for k in _NECROSIS if not present[k][i]]
    good = np.array([not e for e in errors], dtype=bool)
    lists = {k: v.tolist() for k, v in values.items()}
    names = (*REQUIRED, *OPTIONAL)
    given_rows = np.stack([present[k] for k in names], axis=1).tolist()
    for i, r in enumerate(rows):
        g = grid[i]
        r.given = [None if _blank(g[j]) else g[j] for j in given_idx]
        if extra_idx:
            r.extra = [None if _blank(g[j]) else g[j] for j in extra_idx]
        bad = {k for k, _ in errors[i]}
        r.inputs = {k: lists[k][i] for k, has in zip(names, given_rows[i], strict=True)
                    if has and k not in bad}
        if bad:
            r.status, r.error_field = "error", errors[i][0][0]
            r.error = "; ".join(m for _, m in errors[i])
    necrotic = good & given.all(axis=0)
    intact = np.flatnonzero(good & ~necrotic)
    cols = {k: values[k][intact] for k in REQUIRED}
    weight = np.where(present["weight_kg"], values["weight_kg"], np.nan)[intact]
    invalid = _vectorised([rows[i] for i in intact.tolist()], cols, weight)
    for r in invalid + [rows[i] for i in np.flatnonzero(necrotic).tolist()]:
        _one_hip(r)
    return rows


def run_batch(table: Table, *,
              progress: Callable[[int, int], None] | None = None) -> BatchRun:
    """Analyse every row of ``table``.

    Parameters
    ----------
    table : Table
        From :func:`read_table`.
    progress : callable, optional
        Called as ``progress(rows_done, rows_total)`` after each block of rows.

    Returns
    -------
    BatchRun
        One row per data row of the table, in the same order.
    """
    extra = [c for c in table.columns if c and c not in _KNOWN]
    rows: list[BatchRow] = []
    total = len(table.rows)
    for start in range(0, total, _CHUNK):
        rows += _run_chunk(table, table.rows[start:start + _CHUNK])
        if progress is not None:
            progress(len(rows), total)
    return BatchRun(rows, _inputs_of(table), extra)


# ------------------------------------------------------------------------------ writing


def write_csv(run: BatchRun) -> bytes:
    """The output table as UTF-8 CSV (comma separated, full precision)."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\r\n")
    w.writerow([csv_cell(c) for c in run.columns()])
    # None → "", a float → repr (round-trips); text that starts like a formula gets "'".
    w.writerows([csv_cell(v, keep_numbers=True) for v in row] for row in run.records())
    return buf.getvalue().encode("utf-8")


_XLSX_PARTS = {
    "[Content_Types].xml": (
        '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
        '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
        '<Default Extension="rels" '
        'ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
        '<Default Extension="xml" ContentType="application/xml"/>'
        '<Override PartName="/xl/workbook.xml" ContentType="application/'
        'vnd.openxmlformats-officedocument.spreadsheetml.sheet.main+xml"/>'
        '<Override PartName="/xl/worksheets/sheet1.xml" ContentType="application/'
        'vnd.openxmlformats-officedocument.spreadsheetml.worksheet+xml"/></Types>'),
    "_rels/.rels": (
        '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
        '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
        '<Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/'
        '2006/relationships/officeDocument" Target="xl/workbook.xml"/></Relationships>'),
    "xl/workbook.xml": (
        '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
        '<workbook xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main" '
        'xmlns:r="http://schemas.openxmlformats.org/officeDocument/2006/relationships">'
        '<sheets><sheet name="results" sheetId="1" r:id="rId1"/></sheets></workbook>'),
    "xl/_rels/workbook.xml.rels": (
        '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
        '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
        '<Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/'
        '2006/relationships/worksheet" Target="worksheets/sheet1.xml"/></Relationships>'),
}
_XML_BAD = dict.fromkeys([*range(0, 9), 11, 12, *range(14, 32)])  # not allowed in XML 1.0


def _xlsx_cell(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "<c/>"
    if isinstance(v, bool):
        v = str(v).upper()
    if isinstance(v, int | float):
        return f"<c><v>{v!r}</v></c>"
    text = escape(str(v).translate(_XML_BAD))
    # inline text is never a formula, so "=..." stays text (no spreadsheet injection)
    return f'<c t="inlineStr"><is><t xml:space="preserve">{text}</t></is></c>'


def write_xlsx(run: BatchRun) -> bytes:
    """The output table as an XLSX workbook (one sheet ``results``; numbers as numbers,
    full precision).

    Written directly as SpreadsheetML (a few fixed parts and one sheet of inline cells):
    ten times faster than a general workbook library for 100,000 rows.
    """
    body = ["<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>\n"
            '<worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main">'
            "<sheetData>"]
    for rec in (run.columns(), *run.records()):
        body.append("<row>" + "".join(map(_xlsx_cell, rec)) + "</row>")
    body.append("</sheetData></worksheet>")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, xml in _XLSX_PARTS.items():
            z.writestr(name, xml)
        z.writestr("xl/worksheets/sheet1.xml", "".join(body))
    return buf.getvalue()


def write_table(run: BatchRun, fmt: str) -> bytes:
    """The output table as ``"csv"`` or ``"xlsx"`` bytes."""
    if fmt == "csv":
        return write_csv(run)
    if fmt == "xlsx":
        return write_xlsx(run)
    raise ValueError(f"unknown output format {fmt!r} (csv or xlsx)")


# ------------------------------------------------------------------------------ storing


@dataclass
class StoreSummary:
    """What :func:`store_rows` stored."""

    analyses: int = 0
    patients_created: int = 0
    without_patient: int = 0


def store_rows(session: Any, run: BatchRun, *, user: Any, channel: str = "web",
               progress: Callable[[int, int], None] | None = None) -> StoreSummary:
    """Store every good row as an analysis through the services (audited as usual).

    With a role that sees patient records, a row with an ``identifier`` becomes an
    analysis of that patient (created when missing); researchers, and rows without an
    identifier, get analyses without a patient (the identifier is then not stored).

    Raises
    ------
    BatchFileError
        When more than :data:`MAX_STORE_ROWS` rows would be stored (nothing stored).
    """
    from pydantic import ValidationError

    from app.services import analyses, patients
    from app.services.errors import DomainError
    from app.services.patients import PatientData

    good = [r for r in run.rows if r.ok]
    if len(good) > MAX_STORE_ROWS:
        raise BatchFileError(f"at most {MAX_STORE_ROWS:,} rows are stored per run; this "
                             f"file has {len(good):,} good rows")
    with_patient = bool(user.may_see_patients)
    if with_patient:  # check every identifier before the first record is written
        for r in good:
            if r.identifier:
                try:
                    PatientData.model_validate({"identifier": r.identifier})
                except ValidationError as exc:
                    raise BatchFileError(
                        f"row {r.row}: identifier {r.identifier[:70]!r} is not a valid "
                        f"medical record number ({exc.errors()[0]['msg']}); nothing stored"
                    ) from exc
    out = StoreSummary()
    for i, r in enumerate(good, start=1):
        patient_id = None
        try:
            if r.identifier and with_patient:
                p = patients.find_by_identifier(session, r.identifier, user)
                if p is None:
                    data = PatientData.model_validate({"identifier": r.identifier})
                    p = patients.create_patient(session, data, user=user, channel=channel)
                    out.patients_created += 1
                patient_id = p.id
            a = analyses.create_analysis(session, hip_inputs(r.inputs), user=user,
                                         patient_id=patient_id, channel=channel)
        except DomainError as exc:  # e.g. a deleted patient record: this row only
            session.rollback()
            r.note = f"not stored: {exc.message}"
            continue
        r.analysis_id, r.patient_id = a.id, patient_id
        out.analyses += 1
        out.without_patient += patient_id is None
        if progress is not None and (i % 100 == 0 or i == len(good)):
            progress(i, len(good))
    run.stored = True
    return out
