"""Failed-login counters shared by every server process (the lock-out state)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, UTCDateTime

__all__ = ["LoginThrottle"]


class LoginThrottle(Base):
    """Failures of one key (``user:<name>`` or ``addr:<ip>``) in the current window and,
    when the limit was reached, the end of the lock-out."""

    __tablename__ = "login_throttle"

    key: Mapped[str] = mapped_column(String(120), primary_key=True)
    failures: Mapped[int] = mapped_column(Integer, default=0)
    window_start: Mapped[datetime] = mapped_column(UTCDateTime)
    locked_until: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)
