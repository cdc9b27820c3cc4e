"""Accounts, roles and API keys."""

from __future__ import annotations

import unicodedata
from datetime import datetime

from sqlalchemy import Boolean, ForeignKey, Integer, String
from sqlalchemy.orm import Mapped, mapped_column, relationship, validates

from app.models.base import Base, UTCDateTime, utcnow

__all__ = ["User", "ApiKey", "ROLES", "username_key"]

#: Roles: administrators manage accounts and see deleted patients; clinicians work with
#: patient records; researchers may compute and store anonymous analyses only.
ROLES = ("admin", "clinician", "researcher")


def username_key(username: str) -> str:
    """The form in which user names are unique and looked up: NFC, trimmed, case-folded
    (``Admin`` and ``admin`` are one account, as the login throttle counts them)."""
    return unicodedata.normalize("NFC", username.strip()).casefold()


class User(Base):
    """A person (or, with ``is_service``, a hospital system holding an API key)."""

    __tablename__ = "users"

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    #: :func:`username_key` of ``username`` (set with it), unique.
    username_key: Mapped[str] = mapped_column(String(200), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str | None] = mapped_column(String(255), default=None)
    is_active: Mapped[bool] = mapped_column(Boolean, default=True)
    is_service: Mapped[bool] = mapped_column(Boolean, default=False)
    must_change_password: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    last_login_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    #: Browser sessions carry the epoch they were opened in; logging out or changing the
    #: password increments it, which ends every older session cookie of the user on the
    #: server side (the signed cookie itself cannot be recalled).
    session_epoch: Mapped[int] = mapped_column(Integer, default=0, server_default="0")

    @validates("username")
    def _keep_key(self, _attr: str, value: str) -> str:
        self.username_key = username_key(value)
        return value

    @property
    def is_admin(self) -> bool:
        """Whether the user administers the installation."""
        return self.role == "admin"

    @property
    def may_see_patients(self) -> bool:
        """Whether the user may read patient records (researchers may not)."""
        return self.role in ("admin", "clinician")

    def __repr__(self) -> str:
        return f"User(id={self.id!r}, username={self.username!r}, role={self.role!r})"


class ApiKey(Base):
    """An API key; only its SHA-256 is stored. It acts as its (service) user."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    prefix: Mapped[str] = mapped_column(String(16), index=True)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
    #: When the key last authenticated a request, to a minute
    #: (``app.services.users.LAST_USED_RESOLUTION``); ``None`` if never used.
    last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)

    user: Mapped[User] = relationship(foreign_keys=[user_id], lazy="joined")
