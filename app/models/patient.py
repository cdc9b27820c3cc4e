"""Patients: every personal field is optional except the unique identifier (MRN)."""

from __future__ import annotations

import unicodedata
from datetime import date, datetime

from sqlalchemy import Date, ForeignKey, String, Text
from sqlalchemy.orm import Mapped, mapped_column, validates

from app.core.text import search_key
from app.models.base import Base, UTCDateTime, utcnow

__all__ = ["Patient", "SEXES", "SIDES", "identifier_key"]

SEXES = ("female", "male", "other", "unknown")
#: A patient's hip(s) of interest; each analysis stores the hip it analyses
#: (:attr:`app.models.analysis.Analysis.side`), this is only its default.
SIDES = ("left", "right", "both")


def identifier_key(identifier: str) -> str:
    """The MRN as compared for uniqueness: trimmed, NFC-normalised and case-folded, so
    that ``case-a`` and `` CASE-A`` are the same patient. Migration 0007 holds a frozen
    copy of this rule."""
    return unicodedata.normalize("NFC", identifier.strip()).casefold()


class Patient(Base):
    """A patient record; ``deleted_at`` marks a soft delete (seen by administrators)."""

    __tablename__ = "patients"

    id: Mapped[int] = mapped_column(primary_key=True)
    identifier: Mapped[str] = mapped_column(String(64), unique=True)
    #: :func:`identifier_key` of ``identifier`` (unique): MRNs differing only in case or
    #: surrounding blanks are one patient. Kept in step by :meth:`_identifier_changed`.
    identifier_key: Mapped[str] = mapped_column(String(200), unique=True)
    name: Mapped[str | None] = mapped_column(String(200), default=None)
    #: ``name`` without accents and case (:func:`app.core.text.search_key`), kept in step
    #: by :meth:`_name_changed`, so that a plain LIKE finds "Žiga" for "ziga" on SQLite
    #: and PostgreSQL alike.
    name_search: Mapped[str | None] = mapped_column(String(400), default=None)
    sex: Mapped[str | None] = mapped_column(String(16), default=None)
    birth_date: Mapped[date | None] = mapped_column(Date, default=None)
    side: Mapped[str | None] = mapped_column(String(8), default=None)
    notes: Mapped[str | None] = mapped_column(Text, default=None)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    deleted_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)

    @validates("identifier")
    def _identifier_changed(self, _key: str, value: str | None) -> str | None:
        # None is left to the database's NOT NULL (an integrity error, not a crash here)
        if value is not None:
            self.identifier_key = identifier_key(value)
        return value

    @validates("name")
    def _name_changed(self, _key: str, value: str | None) -> str | None:
        self.name_search = search_key(value)
        return value

    @property
    def is_deleted(self) -> bool:
        """Whether the record was (soft) deleted."""
        return self.deleted_at is not None
