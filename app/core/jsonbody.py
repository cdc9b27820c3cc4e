"""JSON from request bodies and uploaded files, with its nesting bounded.

``json.loads`` recurses once per level of nesting: 5,000 nested arrays raise
``RecursionError`` (a 500 where it was not caught), and a depth just under the
interpreter's limit still reaches code that walks the document recursively. No document
of ours nests deeper than a few levels, so the depth is checked first, in one linear pass
over the text, and a deeper document is refused as invalid.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["MAX_DEPTH", "JsonTooDeep", "nesting_depth", "loads_bounded"]

#: Deepest nesting of arrays and objects accepted (a FHIR bundle needs about 8).
MAX_DEPTH = 64
# A JSON string (escapes included); what is inside it is not structure.
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)


class JsonTooDeep(ValueError):
    """The document nests arrays and objects deeper than :data:`MAX_DEPTH`."""


def nesting_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in ``text`` outside strings (linear time)."""
    bare = _STRING.sub("", text).encode("utf-8", "surrogatepass")
    b = np.frombuffer(bare, dtype=np.uint8)
    step = ((b == 0x5B) | (b == 0x7B)).astype(np.int32) - ((b == 0x5D) | (b == 0x7D))
    return int(np.cumsum(step).max(initial=0))


def loads_bounded(text: str | bytes, *, max_depth: int = MAX_DEPTH,
                  parse_float: Callable[[str], Any] | None = None,
                  parse_constant: Callable[[str], Any] | None = None) -> Any:
    """``json.loads`` of ``text`` after checking its nesting.

    Raises
    ------
    JsonTooDeep
        Nested deeper than ``max_depth``.
    ValueError
        Not JSON (``json.JSONDecodeError``), bytes not UTF-8 (``UnicodeDecodeError``),
        or whatever ``parse_float`` / ``parse_constant`` raise.
    """
    if isinstance(text, bytes | bytearray):
        text = bytes(text).decode("utf-8-sig")
    if nesting_depth(text) > max_depth:
        raise JsonTooDeep(f"nested deeper than {max_depth} levels")
    try:
        return json.loads(text, parse_float=parse_float, parse_constant=parse_constant)
    except RecursionError:  # cannot happen after the check; kept as a last guard
        raise JsonTooDeep(f"nested deeper than {max_depth} levels") from None
