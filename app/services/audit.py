"""Audit trail: one row per action on a record, in the same transaction as the action."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import date, datetime, timedelta
from typing import Any, cast

from sqlalchemy import Select, Table, func, insert, or_, select
from sqlalchemy.orm import Session

from app.core.clock import day_start
from app.core.csvsafe import csv_cell
from app.models import AuditEvent, User, utcnow

__all__ = ["record", "record_access", "record_list", "recent", "AuditFilter", "search",
           "export_csv", "csv_cell", "EXPORT_MAX_ROWS"]

#: An export larger than this is cut (the page says so); narrow the filter instead.
EXPORT_MAX_ROWS = 100_000

_TABLE = cast(Table, AuditEvent.__table__)
#: One statement for every event, its values bound at execution (building ``.values()``
#: per call cost more than the INSERT itself).
_INSERT = insert(_TABLE)


def record(session: Session, *, user: User | None, action: str, entity: str | None = None,
           entity_id: int | None = None, channel: str = "web",
           actor: str | None = None, record_count: int | None = None,
           at: datetime | None = None) -> None:
    """Add an audit event (committed with the caller's transaction).

    Parameters
    ----------
    action : str
        Dotted verb, e.g. ``"patient.create"``, ``"analysis.read"``, ``"user.login"``.
    entity, entity_id
        Kind and id of the record acted on; never names or other personal data.
    channel : str
        ``"web"``, ``"api"`` or ``"cli"``.
    record_count : int or None
        For a list or export: how many records it returned.
    at : datetime, optional
        When it happened (UTC; default now), e.g. the ``created_at`` of the record.

    Notes
    -----
    The trail is append-only: this module only inserts, and database triggers
    (migration 0007) refuse UPDATE and DELETE of ``audit_events``.
    """
    # A plain INSERT in the caller's transaction: audit rows are never read back in the
    # same request, so they need none of the ORM's bookkeeping (a second flush).
    session.execute(_INSERT, {
        "at": at or utcnow(),
        "user_id": user.id if user is not None else None,
        "actor": actor or (user.username if user is not None else "system"),
        "action": action, "entity": entity, "entity_id": entity_id, "channel": channel,
        "record_count": record_count,
    })


def record_access(session: Session, *, user: User, action: str, entity: str,
                  entity_id: int, channel: str = "web") -> None:
    """Audit a read of a record (view, report, export) and commit at once."""
    record(session, user=user, action=action, entity=entity, entity_id=entity_id,
           channel=channel)
    session.commit()


def record_list(session: Session, *, user: User, action: str, count: int,
                entity: str | None = None, entity_id: int | None = None,
                channel: str = "web") -> None:
    """Audit a read of a list of records (``patient.list``, ``analysis.list``) with the
    number returned, and commit at once; ``entity``/``entity_id`` name the parent (the
    patient whose analyses were listed)."""
    record(session, user=user, action=action, entity=entity, entity_id=entity_id,
           channel=channel, record_count=count)
    session.commit()


def recent(session: Session, *, limit: int = 200, offset: int = 0) -> list[AuditEvent]:
    """The newest audit events first."""
    stmt = select(AuditEvent).order_by(AuditEvent.id.desc()).limit(limit).offset(offset)
    return list(session.scalars(stmt))


@dataclass(frozen=True)
class AuditFilter:
    """Which audit events to show; every criterion left ``None`` matches all.

    Attributes
    ----------
    actor : str or None
        User name of the actor, exactly (``"system"``, ``"anonymous"`` for those).
    action : str or None
        An action (``"user.create"``), or its first part (``"user"``: every ``user.*``).
    entity : str or None
        Kind of record (``"patient"``, ``"analysis"``, ``"user"``, ``"api_key"``).
    entity_id : int or None
        Id of the record.
    since, until : date or None
        First and last day in the clinic's time zone (:mod:`app.core.clock`), both
        included.
    """

    actor: str | None = None
    action: str | None = None
    entity: str | None = None
    entity_id: int | None = None
    since: date | None = None
    until: date | None = None

    def apply(self, stmt: Select[Any]) -> Select[Any]:
        """``stmt`` restricted to the matching events."""
        if self.actor:
            stmt = stmt.where(AuditEvent.actor == self.actor)
        if self.action:
            stmt = stmt.where(or_(AuditEvent.action == self.action,
                                  AuditEvent.action.startswith(self.action + ".",
                                                               autoescape=True)))
        if self.entity:
            stmt = stmt.where(AuditEvent.entity == self.entity)
        if self.entity_id is not None:
            stmt = stmt.where(AuditEvent.entity_id == self.entity_id)
        if self.since is not None:
            stmt = stmt.where(AuditEvent.at >= day_start(self.since))
        if self.until is not None:
            end = day_start(self.until + timedelta(days=1))
            stmt = stmt.where(AuditEvent.at < end)
        return stmt


def search(session: Session, filt: AuditFilter, *, limit: int = 100,
           offset: int = 0) -> tuple[list[AuditEvent], int]:
    """The matching events, newest first, and how many match in all."""
    total = session.scalar(filt.apply(select(func.count()).select_from(AuditEvent))) or 0
    stmt = filt.apply(select(AuditEvent)).order_by(AuditEvent.id.desc())
    return list(session.scalars(stmt.limit(limit).offset(offset))), int(total)


_CSV_COLUMNS = ("id", "at_utc", "actor", "user_id", "action", "entity", "entity_id",
                "channel", "record_count")


def export_csv(events: Iterable[AuditEvent]) -> str:
    """Audit events as CSV with a header row, safe to open in a spreadsheet."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n")
    w.writerow(_CSV_COLUMNS)
    for e in events:
        w.writerow([csv_cell(v) for v in (e.id, e.at, e.actor, e.user_id, e.action,
                                          e.entity, e.entity_id, e.channel,
                                          e.record_count)])
    return buf.getvalue()
