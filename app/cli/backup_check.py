"""Checks of a JSON backup against the limits of the target database, made before
``hipstress restore`` writes anything (:mod:`app.cli.backup`).

SQLite keeps what it is given: a ``VARCHAR(64)`` column holds 70 characters, text may
hold NUL, an INTEGER column any 64-bit number. PostgreSQL refuses each of these, so a
backup of a SQLite database can fail half-way into PostgreSQL. Every row is checked
first; a problem is reported by table, column, row number and limit — never by value
(the values may be password hashes, API key hashes or patient data).
"""

from __future__ import annotations

from datetime import date, datetime
from typing import Any

__all__ = ["MAX_PROBLEMS", "problems"]

#: Problems listed at most (the count of the rest is given).
MAX_PROBLEMS = 20
_INT32 = (-(2**31), 2**31 - 1)


def _text_problem(value: str, length: int | None, postgres: bool) -> str | None:
    if length is not None and len(value) > length:
        return f"{len(value)} characters, the target allows {length}"
    if postgres and "\x00" in value:
        return "holds a NUL character, which PostgreSQL text cannot"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return "holds a lone surrogate, which is not UTF-8"
    return None


def _json_problem(value: Any, postgres: bool) -> str | None:
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            p = _text_problem(v, None, postgres)
            if p:
                return p.replace("holds", "a text in it holds")
        elif isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return None


def _value_problem(column: Any, value: Any, postgres: bool) -> str | None:
    """Why ``value`` (as read from the dump) does not fit ``column``, or None."""
    from sqlalchemy import JSON, Boolean, Date, DateTime, Integer, LargeBinary, String

    if value is None:
        if not column.nullable:
            return "is empty, the target requires a value"
        return None
    typ = column.type
    impl = getattr(typ, "impl", typ)
    if isinstance(impl, DateTime | Date):
        if not isinstance(value, str):
            return "is not a date"
        try:
            (datetime if isinstance(impl, DateTime) else date).fromisoformat(value)
        except ValueError:
            return "is not a date"
        return None
    if isinstance(impl, Boolean):
        return None if isinstance(value, bool | int) else "is not true or false"
    if isinstance(impl, Integer):
        if isinstance(value, bool) or not isinstance(value, int):
            return "is not a whole number"
        if postgres and not _INT32[0] <= value <= _INT32[1] and \
                type(impl).__name__ == "Integer":
            return "is beyond PostgreSQL's INTEGER range"
        return None
    if isinstance(impl, LargeBinary):
        return None if isinstance(value, str) else "is not binary data"
    if isinstance(impl, String):
        if not isinstance(value, str):
            return "is not text"
        return _text_problem(value, impl.length, postgres)
    if isinstance(impl, JSON):
        return _json_problem(value, postgres)
    return None


def problems(dump: dict[str, Any], dialect: str) -> list[str]:
    """Every way the rows of ``dump`` break the target's schema (at most
    :data:`MAX_PROBLEMS` listed, then a count), for the ``dialect`` written into.

    Parameters
    ----------
    dump : dict
        A JSON backup (``tables``: name → ``columns`` and ``rows``).
    dialect : str
        ``"postgresql"`` or ``"sqlite"``.

    Returns
    -------
    list of str
        Empty when every row fits.
    """
    from app.models import Base

    postgres = dialect == "postgresql"
    out: list[str] = []
    extra = 0
    tables = dump.get("tables")
    if not isinstance(tables, dict):
        return ["the file has no tables"]
    known = Base.metadata.tables
    for name in tables:
        if name not in known:
            out.append(f"table {name!r} is not part of this version's schema")
    for table in Base.metadata.sorted_tables:
        data = tables.get(table.name)
        if not data:
            continue
        columns = data.get("columns") or []
        unknown = [c for c in columns if c not in table.c]
        if unknown:
            out.append(f"{table.name}: unknown columns {', '.join(map(repr, unknown))}")
            continue
        cols = [table.c[c] for c in columns]
        for i, row in enumerate(data.get("rows") or [], start=1):
            found: list[str] = []
            if not isinstance(row, list) or len(row) != len(cols):
                found.append(f"{table.name} row {i}: not {len(cols)} values")
            else:
                for c, v in zip(cols, row, strict=True):
                    p = _value_problem(c, v, postgres)
                    if p is not None:
                        found.append(f"{table.name} row {i}, column {c.name}: {p}")
            for f in found:
                if len(out) < MAX_PROBLEMS:
                    out.append(f)
                else:
                    extra += 1
    if extra:
        out.append(f"… and {extra} more")
    return out
