"""Analyses: immutable records of one computation (inputs, results, model version)."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Any

from sqlalchemy import JSON, ForeignKey, String, func, select
from sqlalchemy.orm import Mapped, aliased, column_property, mapped_column, relationship

from app.models.base import Base, UTCDateTime, utcnow
from app.models.user import User

__all__ = ["Analysis"]


class Analysis(Base):
    """One stored analysis; never updated. A "change" is a new row whose
    ``previous_id`` points to the analysis it replaces.

    ``inputs`` holds the :class:`app.schemas.inputs.HipInputs` fields in the clinician's
    units (``l_mm`` ... ``ce_deg``, ``weight_kg``, ``necrosis``); ``results`` the result
    object of :func:`app.services.compute.compute`.
    """

    __tablename__ = "analyses"

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[int | None] = mapped_column(
        ForeignKey("patients.id"), index=True, default=None)
    kind: Mapped[str] = mapped_column(String(16), default="hip")
    inputs: Mapped[dict[str, Any]] = mapped_column(JSON)
    results: Mapped[dict[str, Any]] = mapped_column(JSON)
    model_version: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[int] = mapped_column(ForeignKey("users.id"))
    previous_id: Mapped[int | None] = mapped_column(
        ForeignKey("analyses.id"), index=True, default=None)

    author: Mapped[User] = relationship(foreign_keys=[created_by], lazy="joined")
    if TYPE_CHECKING:
        #: Id of the first analysis that corrects this one (None while it is current);
        #: a read-only column computed by the query (mapped below the class).
        superseded_by: Mapped[int | None]


# The newest analysis never has a successor; a corrected one points to the first analysis
# that corrects it. Loaded with every analysis (one correlated subquery on the indexed
# previous_id), so lists, pages and files can say "superseded" without extra queries.
_successor = aliased(Analysis)
Analysis.superseded_by = column_property(
    select(func.min(_successor.id))
    .where(_successor.previous_id == Analysis.id)
    .correlate_except(_successor)
    .scalar_subquery()
)
