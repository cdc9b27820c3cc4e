"""Stored text obeys the input rules (:mod:`app.schemas.text`): a guard on every ORM
flush, and a scan (``hipstress check``) that finds — and with ``repair`` fixes — rows
written before the rules held.

A lone surrogate or a NUL that reaches the database makes every later read of the row
fail (the response cannot be encoded; PostgreSQL cannot hold NUL at all), so the last
line of defence is the flush: a row breaking the rules is refused there, the
transaction is rolled back and nothing of the request is stored.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from sqlalchemy import JSON, String, Text, inspect, select, update
from sqlalchemy.orm import Session

from app.models import AuditEvent, Base
from app.schemas.text import json_text_problem, repair_json, repair_text, text_problem

__all__ = ["StoredTextRefused", "check_flush", "Finding", "scan"]

#: Rows the scan reports but never rewrites: the audit trail is append-only (database
#: triggers refuse UPDATE), and it is the record of what happened.
_APPEND_ONLY = {AuditEvent.__tablename__}


class StoredTextRefused(ValueError):
    """A value about to be stored breaks the text rules (a bug upstream of the flush:
    inputs are validated with the same rules at the boundary)."""


def _problem(column: Any, value: Any) -> str | None:
    if value is None:
        return None
    if isinstance(column.type, JSON):
        found = json_text_problem(value)
        return None if found is None else (
            ".".join(str(p) for p in found[0]) + ": " + found[1])
    if isinstance(column.type, String) and isinstance(value, str):
        return text_problem(value, multiline=isinstance(column.type, Text))
    return None


def _text_columns(mapper: Any) -> Iterator[tuple[str, Any]]:
    for attr in mapper.column_attrs:
        column = attr.columns[0]
        if isinstance(column.type, JSON | String):
            yield attr.key, column


def check_flush(session: Session, _context: Any, _instances: Any) -> None:
    """``before_flush`` hook: refuse new or changed rows whose text breaks the rules."""
    for obj in (*session.new, *session.dirty):
        state = inspect(obj)
        for key, column in _text_columns(state.mapper):
            if key not in state.dict:
                continue
            if (problem := _problem(column, state.dict[key])) is not None:
                raise StoredTextRefused(
                    f"{state.mapper.class_.__name__}.{key}: {problem}; not stored")


@dataclass(frozen=True)
class Finding:
    """One stored value breaking the rules."""

    table: str
    row_id: Any
    column: str
    problem: str
    repaired: bool


def scan(session: Session, *, repair: bool = False, batch: int = 500) -> list[Finding]:
    """Every stored value breaking the text rules; with ``repair`` each is rewritten
    (lone surrogates → U+FFFD, NUL and control characters removed; audit rows are only
    reported) and committed."""
    findings: list[Finding] = []
    for mapper in Base.registry.mappers:
        name = str(getattr(mapper.local_table, "name", mapper.class_.__name__))
        pk = mapper.primary_key
        columns = list(_text_columns(mapper))
        if len(pk) != 1 or not columns:
            continue
        attrs = [getattr(mapper.class_, key) for key, _ in columns]
        query = select(pk[0], *attrs).order_by(pk[0]).execution_options(yield_per=batch)
        fixes: list[tuple[Any, dict[str, Any]]] = []
        for row in session.execute(query):
            values: dict[str, Any] = {}
            for (key, column), value in zip(columns, row[1:], strict=True):
                if (problem := _problem(column, value)) is None:
                    continue
                fix = repair and name not in _APPEND_ONLY
                findings.append(Finding(name, row[0], key, problem, fix))
                if fix:
                    values[key] = (repair_json(value) if isinstance(column.type, JSON)
                                   else repair_text(value, multiline=isinstance(
                                       column.type, Text)))
            if values:
                fixes.append((row[0], values))
        for row_id, values in fixes:
            session.execute(update(mapper.class_).where(pk[0] == row_id).values(**values)
                            .execution_options(synchronize_session=False))
    if repair:
        session.commit()
    return findings
