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
           "BIDI_CONTROLS", "json_text_problem", "repair_text", "repair_json"]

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


def json_text_problem(value: Any, path: tuple[str | int, ...] = ()
                      ) -> tuple[tuple[str | int, ...], str] | None:
    """The first string (key or value) of a JSON value that may not be stored: its path
    and why (line breaks and tabs allowed), or ``None``.

    Iterative, so that a deeply nested value cannot exhaust the stack.
    """
    stack: list[tuple[tuple[str | int, ...], Any]] = [(path, value)]
    while stack:
        where, v = stack.pop()
        if isinstance(v, str):
            if (problem := text_problem(v, multiline=True)) is not None:
                return where, problem
        elif isinstance(v, dict):
            for k, item in v.items():
                if isinstance(k, str) and (problem := text_problem(k)) is not None:
                    return (*where, "<key>"), problem
                stack.append(((*where, str(k)), item))
        elif isinstance(v, list | tuple):
            stack.extend(((*where, i), item) for i, item in enumerate(v))
    return None


def repair_text(value: str, *, multiline: bool = False) -> str:
    """``value`` with what :func:`text_problem` refuses replaced: a lone surrogate by
    U+FFFD, NUL and other control characters removed."""
    out = []
    for ch in value:
        if unicodedata.category(ch) == "Cs":
            out.append("\ufffd")
        elif (ch < " " or ch == "\x7f") and not (multiline and ch in _MULTILINE_OK):
            continue
        else:
            out.append(ch)
    return "".join(out)


def repair_json(value: Any) -> Any:
    """A JSON value with every string repaired (:func:`repair_text`)."""
    if isinstance(value, str):
        return repair_text(value, multiline=True)
    if isinstance(value, dict):
        return {repair_text(k) if isinstance(k, str) else k: repair_json(v)
                for k, v in value.items()}
    if isinstance(value, list):
        return [repair_json(v) for v in value]
    return value
