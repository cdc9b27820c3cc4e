"""Comparing an imported file's results with their recomputation
(:mod:`app.services.archive`): which quantities differ, beyond which tolerance."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

__all__ = ["REL_TOL", "ABS_TOL", "differences", "finite", "quoted"]

#: A recomputed value differs from the file's when it is not within this relative
#: tolerance (or, for values near zero, the absolute one): far above the round-off of
#: the same model on another machine, far below any change a clinician could notice.
REL_TOL = 1e-9
ABS_TOL = 1e-12
_MAX_TEXT = 200  # characters of a text value quoted in a difference


def finite(text: str) -> float:
    """``text`` as a finite float (raises ``ValueError`` otherwise)."""
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"number out of range: {text[:40]}")
    return v


def _leaves(obj: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    # The keys of exports.flatten (the CSV's), so JSON and CSV files compare alike.
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{prefix}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{prefix}.{i}")
    else:
        yield prefix, obj


def _as_csv_value(v: Any) -> Any:
    """A value as the CSV gives it back: text turned into None, bool or float."""
    if v is None or isinstance(v, bool):
        return v
    text = repr(v) if isinstance(v, float) else str(v)
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return finite(text)
    except (ValueError, OverflowError):
        return text


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _same(old: Any, new: Any) -> bool:
    if _is_number(old) and _is_number(new):
        try:
            return math.isclose(float(old), float(new), rel_tol=REL_TOL, abs_tol=ABS_TOL)
        except OverflowError:  # an integer too large for a float
            return bool(old == new)
    return type(old) is type(new) and bool(old == new)


def quoted(v: Any) -> Any:
    if isinstance(v, str) and len(v) > _MAX_TEXT:
        return v[:_MAX_TEXT] + "…"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 2**63:
        return str(v)[:_MAX_TEXT]
    return v


def differences(file_results: dict[str, Any], new_results: dict[str, Any], *,
                from_csv: bool = False) -> list[dict[str, Any]]:
    """The result quantities whose recomputed value differs from the file's.

    Numbers differ when they are not within :data:`REL_TOL` (relative) or
    :data:`ABS_TOL` (absolute, near zero); text and truth values when they are not
    equal; a quantity on one side only is listed with ``None`` on the other.
    ``results.model_version`` is left out (provenance records it).

    Returns
    -------
    list of dict
        ``{quantity, old, new}`` with dotted names (``results.stress.pmax_bw``), in the
        order of the recomputed results, then those only in the file.
    """
    old = dict(_leaves(file_results, "results"))
    new = dict(_leaves(new_results, "results"))
    out = []
    for key in [*new, *(k for k in old if k not in new)]:
        if key == "results.model_version":
            continue
        o, n = old.get(key), new.get(key)
        if from_csv:
            o, n = _as_csv_value(o), _as_csv_value(n)
        if not _same(o, n):
            out.append({"quantity": key, "old": quoted(o), "new": quoted(n)})
    return out
