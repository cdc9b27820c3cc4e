"""Parsing the cells of a batch file: numbers (decimal point or comma), text cells,
and one input column of a block checked at once with the form's and the API's
messages."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.services.batch.reading import _blank, shorten
from hipmodel.validation import PARAMETERS


def _hint(name: str) -> str:
    p = PARAMETERS[name]
    return f"{p.minimum:g} to {p.maximum:g} {p.unit}"


def parse_number(cell: Any) -> float | None:
    """A cell as a number: numbers as they are, text with a decimal point or comma;
    None when it is not a number (booleans and dates are not numbers)."""
    if isinstance(cell, bool):
        return None
    if isinstance(cell, int | float):
        try:
            return float(cell)
        except OverflowError:  # an integer beyond 1.8e308: not a finite number anyway
            return float("inf")
    if isinstance(cell, str):
        try:
            return float(cell.strip().replace(",", "."))
        except ValueError:
            return None
    return None


def _text(cell: Any) -> str | None:
    if _blank(cell):
        return None
    if isinstance(cell, float) and cell.is_integer():
        return str(int(cell))  # an identifier typed as a number in Excel
    return str(cell).strip()


def _column(name: str, cells: list[Any]) -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
    """One input column of a block: values (NaN where not a good number), mask of blank
    cells, and the message of each bad cell by position."""
    p = PARAMETERS[name]
    cells = [None if c == "" else c for c in cells]
    vals: np.ndarray | None = None
    if bool not in set(map(type, cells)):  # numpy would read True as 1
        try:  # numbers and number text in one C loop; None becomes NaN
            vals = np.array(cells, dtype=float)
        except (ValueError, TypeError, OverflowError):  # text, a decimal comma: by cell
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
                           f"({_hint(name)}); {shorten(str(cell).strip())!r} was given")
        else:
            messages[i] = f"{name} ({p.label}) must be a finite number ({_hint(name)})"
    with np.errstate(invalid="ignore"):
        out = np.isfinite(vals) & ~((vals >= p.minimum) & (vals <= p.maximum))
    for i in np.flatnonzero(out).tolist():
        messages[i] = p.message(float(vals[i]))  # the form's and the API's message
    return vals, blank, messages
