"""Batch runs stored as analyses (``hipstress batch --store`` and the batch page)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import ForeignKey, Integer, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, UTCDateTime, utcnow

__all__ = ["BatchRun", "BatchRunRow"]


class BatchRun(Base):
    """One file stored by one user: the file's SHA-256 and the user make the run, so a
    rerun of the same file continues this run instead of storing the rows again."""

    __tablename__ = "batch_runs"
    __table_args__ = (UniqueConstraint("user_id", "file_sha256",
                                       name="uq_batch_runs_user_file"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    file_sha256: Mapped[str] = mapped_column(String(64))
    file_name: Mapped[str] = mapped_column(String(255))
    channel: Mapped[str] = mapped_column(String(16))
    rows_good: Mapped[int] = mapped_column(Integer)
    rows_stored: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime, default=None)


class BatchRunRow(Base):
    """One stored row of a run; the primary key (run, row) makes a second copy of a row
    fail in the database itself, whichever process stores it."""

    __tablename__ = "batch_run_rows"

    run_id: Mapped[int] = mapped_column(ForeignKey("batch_runs.id"), primary_key=True)
    row: Mapped[int] = mapped_column(Integer, primary_key=True)
    analysis_id: Mapped[int] = mapped_column(ForeignKey("analyses.id"), unique=True)
