"""Every text span of a PDF with its printed size, read with pypdf.

pypdf's ``extract_text(visitor_text=...)`` hands each span the text matrix, the current
transformation matrix and the font size; the printed size is the font size times the
scale of ``tm · cm``. Inside a form XObject (WeasyPrint draws centred and end-anchored
SVG text in one) pypdf restarts ``cm`` at the identity, so the matrix in force where the
form was invoked is tracked here and multiplied in.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any

from pypdf import PdfReader

__all__ = ["Span", "text_spans"]

Matrix = tuple[float, float, float, float, float, float]
_IDENTITY: Matrix = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)


@dataclass(frozen=True)
class Span:
    """A piece of text and its printed size [pt]."""

    text: str
    size_pt: float
    page: int


def _mul(m: Any, n: Any) -> Matrix:
    """PDF matrix product m × n (row vectors: apply m, then n)."""
    a, b, c, d, e, f = (float(x) for x in m)
    A, B, C, D, E, F = (float(x) for x in n)
    return (a * A + b * C, a * B + b * D, c * A + d * C, c * B + d * D,
            e * A + f * C + E, e * B + f * D + F)


class _PageReader:
    """Collects the spans of one page (the visitors of ``extract_text``)."""

    def __init__(self, number: int) -> None:
        self.number = number
        self.spans: list[Span] = []
        self.bases: list[Matrix] = [_IDENTITY]  # matrix in force where each form began
        self.pending: Matrix | None = None  # a form invoked, its first operator not seen

    def before(self, op: bytes, args: Any, cm: Any, tm: Any) -> None:
        if self.pending is not None:  # the first operator inside the form: it has begun
            self.bases.append(self.pending)
            self.pending = None
        if op == b"Do":
            self.pending = _mul(cm, self.bases[-1])

    def after(self, op: bytes, args: Any, cm: Any, tm: Any) -> None:
        if op == b"Do":
            if self.pending is not None:  # an image (or an empty form): nothing began
                self.pending = None
            elif len(self.bases) > 1:
                self.bases.pop()

    def visit(self, text: str, cm: Any, tm: Any, font: Any, size: float) -> None:
        if not text.strip():
            return
        _, _, c, d, _, _ = _mul(_mul(tm, cm), self.bases[-1])
        # the height of the glyphs: the text-space y unit, transformed
        self.spans.append(Span(text.strip(), float(size) * math.hypot(c, d), self.number))


def text_spans(pdf: bytes) -> list[Span]:
    """All non-blank text spans of ``pdf`` with their printed font size [pt]."""
    spans: list[Span] = []
    for number, page in enumerate(PdfReader(io.BytesIO(pdf)).pages, start=1):
        r = _PageReader(number)
        page.extract_text(visitor_text=r.visit, visitor_operand_before=r.before,
                          visitor_operand_after=r.after)
        spans += r.spans
    return spans
