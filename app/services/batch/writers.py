"""Writing the output table of a batch run as CSV or XLSX bytes."""

from __future__ import annotations

import csv
import io
import math
import zipfile
from typing import Any
from xml.sax.saxutils import escape

from app.core.csvsafe import csv_cell
from app.services.batch.rows import BatchRun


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
