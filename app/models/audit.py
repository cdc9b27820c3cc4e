"""Audit trail: who did what, when, to which record (identifiers only, no patient data)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import ForeignKey, Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, UTCDateTime, utcnow

__all__ = ["AuditEvent"]


class AuditEvent(Base):
    """One audited action, e.g. ``analysis.create`` on ``analysis`` 12 by user 3.

    Rows are append-only: the code has no update or delete path, and migration 0007
    adds database triggers that refuse UPDATE and DELETE (SQLite and PostgreSQL).
    """

    __tablename__ = "audit_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)
    actor: Mapped[str] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(64))
    entity: Mapped[str | None] = mapped_column(String(32), default=None)
    entity_id: Mapped[int | None] = mapped_column(Integer, default=None)
    channel: Mapped[str] = mapped_column(String(8), default="web")
    #: For reads of lists and exports: how many records were returned.
    record_count: Mapped[int | None] = mapped_column(Integer, default=None)
