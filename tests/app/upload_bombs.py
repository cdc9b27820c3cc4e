"""Hostile upload files made on the fly: an XLSX whose one cell expands to many MiB, a
CSV with a header of many columns (tests and bench/bench_uploads.py)."""

from __future__ import annotations

import zipfile
from pathlib import Path

REQUIRED = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")
_NS = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"
_REL = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
_PARTS = {
    "[Content_Types].xml": (
        '<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats'
        '.org/package/2006/content-types"><Default Extension="rels" ContentType="application'
        '/vnd.openxmlformats-package.relationships+xml"/><Default Extension="xml" '
        'ContentType="application/xml"/><Override PartName="/xl/workbook.xml" ContentType='
        '"application/vnd.openxmlformats-officedocument.spreadsheetml.sheet.main+xml"/>'
        '<Override PartName="/xl/worksheets/sheet1.xml" ContentType="application/vnd.'
        'openxmlformats-officedocument.spreadsheetml.worksheet+xml"/></Types>'),
    "_rels/.rels": (
        '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.'
        'openxmlformats.org/package/2006/relationships"><Relationship Id="rId1" Type="'
        f'{_REL}/officeDocument" Target="xl/workbook.xml"/></Relationships>'),
    "xl/workbook.xml": (
        f'<?xml version="1.0" encoding="UTF-8"?><workbook xmlns="{_NS}" xmlns:r="{_REL}">'
        '<sheets><sheet name="hips" sheetId="1" r:id="rId1"/></sheets></workbook>'),
    "xl/_rels/workbook.xml.rels": (
        '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.'
        'openxmlformats.org/package/2006/relationships"><Relationship Id="rId1" Type="'
        f'{_REL}/worksheet" Target="worksheets/sheet1.xml"/></Relationships>'),
}


def _inline(ref: str, text: str) -> str:
    return f'<c r="{ref}" t="inlineStr"><is><t>{text}</t></is></c>'


def xlsx_bomb(path: Path, cell_mib: int = 256) -> Path:
    """An XLSX of a header row and one data row whose ``identifier`` cell is an inline
    string of ``cell_mib`` MiB (about 1 kB of ZIP per MiB)."""
    letters = "ABCDEFGHIJ"
    header = "".join(_inline(f"{letters[i]}1", n)
                     for i, n in enumerate(("identifier", *REQUIRED)))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name, text in _PARTS.items():
            zf.writestr(name, text)
        with zf.open("xl/worksheets/sheet1.xml", "w", force_zip64=True) as fh:
            fh.write(f'<?xml version="1.0" encoding="UTF-8"?><worksheet xmlns="{_NS}">'
                     f'<sheetData><row r="1">{header}</row><row r="2">'
                     '<c r="A2" t="inlineStr"><is><t>'.encode())
            block = b"A" * 2**20
            for _ in range(cell_mib):
                fh.write(block)
            fh.write(b"</t></is></c></row></sheetData></worksheet>")
    return path


def wide_csv(columns: int) -> bytes:
    """A CSV whose header has ``columns`` distinct names, then one data row."""
    header = ",".join([*REQUIRED, *(f"extra_{i}" for i in range(columns - len(REQUIRED)))])
    return (header + "\n" + ",".join(["1"] * len(REQUIRED)) + "\n").encode()


def xlsx_rows(path: Path, rows: int) -> Path:
    """An XLSX of the required header and ``rows`` data rows of numbers (raw XML, fast)."""
    letters = "ABCDEFGHIJ"
    header = "".join(_inline(f"{letters[i]}1", n) for i, n in enumerate(REQUIRED))
    row = "".join(f"<c><v>{v}</v></c>" for v in (199.1, 60.9, 143.1, 60.6, 17.4, 22.5, 32))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, text in _PARTS.items():
            zf.writestr(name, text)
        with zf.open("xl/worksheets/sheet1.xml", "w", force_zip64=True) as fh:
            fh.write(f'<?xml version="1.0" encoding="UTF-8"?><worksheet xmlns="{_NS}">'
                     f'<sheetData><row r="1">{header}</row>'.encode())
            block = (f"<row>{row}</row>" * 1000).encode()
            for _ in range(rows // 1000):
                fh.write(block)
            fh.write(b"</sheetData></worksheet>")
    return path


def xlsx_many_parts(path: Path, parts: int) -> Path:
    """A ZIP with the parts of a workbook and ``parts`` more empty files."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, text in _PARTS.items():
            zf.writestr(name, text)
        for i in range(parts):
            zf.writestr(f"xl/media/empty{i}.bin", b"")
    return path
