"""Safe text: the one string type of every text input (MRN, name, notes, search query,
user and API key names).

NUL cannot be stored in a PostgreSQL ``text`` column (the driver raises, which used to be
a 500), and a lone surrogate (valid in JSON as ``"\\ud800"``, not in UTF-8) cannot be
encoded for any database or for the response. Both are refused at the boundary with a
message naming the problem, so SQLite and PostgreSQL behave the same.
"""

from __future__ import annotations

import unicodedata
from typing import Annotated, Any

from pydantic import AfterValidator, BeforeValidator

__all__ = ["SafeText", "MultilineText", "check_text", "text_problem", "bidi_problem",
           "BIDI_CONTROLS"]

#: Unicode bidirectional controls (embeddings, overrides, isolates and marks): they
#: reorder the text around them on screen, so a name holding one can pass for another.
BIDI_CONTROLS = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e"
                          "\u2066\u2067\u2068\u2069")


def bidi_problem(value: str) -> str | None:
    """Why ``value`` may not be a display name (user or API key), or ``None``."""
    bad = sorted({f"U+{ord(ch):04X}" for ch in value if ch in BIDI_CONTROLS})
    if bad:
        return ("must not contain bidirectional control characters (" + ", ".join(bad)
                + "): they change how the text around them is displayed")
    return None

#: Control characters allowed in multi-line text (notes); everything else below U+0020
#: (and DEL) is refused.
_MULTILINE_OK = frozenset("\t\n\r")


def text_problem(value: str, *, multiline: bool = False) -> str | None:
    """Why ``value`` may not be stored, or ``None`` when it may."""
    if "\x00" in value:
        return "must not contain the NUL character"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return "must not contain unpaired surrogates (invalid Unicode)"
    for ch in value:
        if (ch < " " or ch == "\x7f") and not (multiline and ch in _MULTILINE_OK):
            return "must not contain control characters"
        if unicodedata.category(ch) == "Cs":  # pragma: no cover - caught by encode above
            return "must not contain unpaired surrogates (invalid Unicode)"
    return None


def check_text(value: str, *, multiline: bool = False) -> str:
    """``value`` unchanged, or :class:`ValueError` saying why it may not be stored."""
    problem = text_problem(value, multiline=multiline)
    if problem:
        raise ValueError(f"text {problem}")
    return value


def _strict_str(v: Any) -> Any:
    # A JSON number or boolean is a client's mistake, not text (pydantic's lax mode would
    # accept neither anyway; this keeps the message in the same words as the numbers').
    if v is not None and not isinstance(v, str):
        raise ValueError(f"must be text; {type(v).__name__} was given")
    return v


#: One-line text: no NUL, no lone surrogates, no control characters.
SafeText = Annotated[str, BeforeValidator(_strict_str), AfterValidator(check_text)]
#: Multi-line text (notes): tabs and line breaks allowed.
MultilineText = Annotated[str, BeforeValidator(_strict_str),
                          AfterValidator(lambda v: check_text(v, multiline=True))]
