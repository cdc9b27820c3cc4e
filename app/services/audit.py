"""Audit trail: one row per action on a record, in the same transaction as the action."""

from __future__ import annotations

from typing import cast

from sqlalchemy import Table, insert, select
from sqlalchemy.orm import Session

from app.models import AuditEvent, User, utcnow

__all__ = ["record", "record_access", "recent"]

_TABLE = cast(Table, AuditEvent.__table__)


def record(session: Session, *, user: User | None, action: str, entity: str | None = None,
           entity_id: int | None = None, channel: str = "web",
           actor: str | None = None) -> None:
    """Add an audit event (committed with the caller's transaction).

    Parameters
    ----------
    action : str
        Dotted verb, e.g. ``"patient.create"``, ``"analysis.read"``, ``"user.login"``.
    entity, entity_id
        Kind and id of the record acted on; never names or other personal data.
    channel : str
        ``"web"``, ``"api"`` or ``"cli"``.
    """
    # A plain INSERT in the caller's transaction: audit rows are never read back in the
    # same request, so they need none of the ORM's bookkeeping (a second flush).
    session.execute(insert(_TABLE).values(
        at=utcnow(),
        user_id=user.id if user is not None else None,
        actor=actor or (user.username if user is not None else "system"),
        action=action, entity=entity, entity_id=entity_id, channel=channel,
    ))


def record_access(session: Session, *, user: User, action: str, entity: str,
                  entity_id: int, channel: str = "web") -> None:
    """Audit a read of a record (view, report, export) and commit at once."""
    record(session, user=user, action=action, entity=entity, entity_id=entity_id,
           channel=channel)
    session.commit()


def recent(session: Session, *, limit: int = 200, offset: int = 0) -> list[AuditEvent]:
    """The newest audit events first."""
    stmt = select(AuditEvent).order_by(AuditEvent.id.desc()).limit(limit).offset(offset)
    return list(session.scalars(stmt))
