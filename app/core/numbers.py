"""Whole numbers from request text (ids, sample indices, Content-Length), and finite
floats from JSON numbers.

``str.isdigit()`` is also true of ``"¹"``, ``"²"``, ``"①"`` and other Unicode digits that
``int()`` refuses, and ``int()`` refuses more than 4,300 digits: a check with
``isdigit()`` followed by ``int()`` turned such input into a 500.
"""

from __future__ import annotations

import math

__all__ = ["whole_number", "finite_float"]

_MAX_DIGITS = 18  # anything longer is out of every range we accept (ids < 2**31)


def whole_number(text: str | None, *, low: int = 0, high: int | None = None) -> int | None:
    """``text`` (surrounding white space ignored) as an integer of ASCII digits within
    ``low`` ≤ n < ``high``, else ``None``.

    >>> whole_number(" 42 "), whole_number("¹"), whole_number("-3"), whole_number("7", low=8)
    (42, None, None, None)
    """
    if text is None:
        return None
    s = text.strip()
    if not s or len(s) > _MAX_DIGITS or not (s.isascii() and s.isdigit()):
        return None
    n = int(s)
    if n < low or (high is not None and n >= high):
        return None
    return n


def finite_float(value: object) -> float | None:
    """A JSON number (int or float, not a boolean) as a finite float, else ``None``.

    An integer above ~1.8e308 has no float: ``float()`` and ``math.isfinite()`` raise
    ``OverflowError`` on it (JSON allows any number of digits), which is not finite.

    >>> finite_float(2), finite_float(10**400), finite_float(True), finite_float(float("nan"))
    (2.0, None, None, None)
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        f = float(value)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None
