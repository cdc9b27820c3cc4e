"""The files of a stored analysis that other programs read: JSON, and CSV rows
``quantity,value,unit`` with the dotted names of the JSON (the archive import reads both
back, :mod:`app.services.archive`)."""

from __future__ import annotations

import csv
import io
import json
from typing import Any

from app.core.csvsafe import csv_cell

__all__ = ["export_json", "export_csv", "flatten"]


def export_json(public: dict[str, Any]) -> str:
    """The stored analysis as pretty-printed JSON (UTF-8)."""
    return json.dumps(public, indent=2, ensure_ascii=False) + "\n"


def flatten(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Nested dicts/lists → ``[("results.force.R_bw", 2.77), ...]`` (dotted keys)."""
    out: list[tuple[str, Any]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += flatten(v, f"{prefix}.{i}")
    else:
        out.append((prefix, obj))
    return out


_UNITS = {
    "_mm": "mm", "_deg": "deg", "_kg": "kg", "R_bw": "1", "R_components_bw": "1",
    "p0_bw": "m^-2", "pmax_bw": "m^-2", "gradient_index_bw": "m^-3", "_mpa": "MPa",
    "_mpa_per_m": "MPa/m", "_bw_per_m2": "m^-2", "muscle_forces_bw": "1", "_n": "N",
}


def _unit(key: str) -> str:
    parts = [p for p in key.split(".") if not p.isdigit()]
    for part in reversed(parts[-2:]):  # the leaf, then its parent (muscle / group names)
        for suffix, unit in _UNITS.items():
            if part.endswith(suffix):
                return unit
    return ""


def export_csv(public: dict[str, Any]) -> str:
    """The stored analysis as CSV with columns ``quantity,value,unit`` (one row per
    input and result value, dotted names as in the JSON)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["quantity", "value", "unit"])
    for k, v in flatten(public):
        # Names and other text could start like a formula; numbers stay numbers.
        w.writerow([csv_cell(k), csv_cell(v), _unit(k)])
    return buf.getvalue()
