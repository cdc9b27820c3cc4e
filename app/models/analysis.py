"""Analyses: immutable records of one computation (inputs, results, model version)."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Any

from sqlalchemy import JSON, Boolean, ForeignKey, Index, String, false, func, select
from sqlalchemy.orm import Mapped, aliased, column_property, mapped_column, relationship

from app.models.base import Base, UTCDateTime, utcnow
from app.models.user import User

__all__ = ["Analysis", "Correction"]


class Analysis(Base):
    """One stored analysis; never updated. A "change" is a new row whose
    ``previous_id`` points to the analysis it replaces.

    ``inputs`` holds the :class:`app.schemas.inputs.HipInputs` fields in the clinician's
    units (``l_mm`` ... ``ce_deg``, ``weight_kg``, ``necrosis``); ``results`` the result
    object of :func:`app.services.compute.compute`. ``provenance`` is set on analyses
    imported from a saved file (:mod:`app.services.archive`): the original id, date and
    model version, and the quantities whose recomputed values differ from the file's.
    ``import_key`` recognises the same saved analysis imported again for the same patient
    (unique per patient); ``superseded_in_source`` marks an imported analysis that was
    already superseded where it was saved (never current here).
    """

    __tablename__ = "analyses"
    __table_args__ = (Index("uq_analyses_patient_import_key", "patient_id", "import_key",
                            unique=True),)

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
    provenance: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    #: The analysed hip, ``"left"`` or ``"right"``; None: not recorded (an analysis
    #: without a patient, or of a patient without a recorded side, stored before
    #: migration 0010 or without a side given). Pictures are then drawn in the model's
    #: right-hip convention and say so.
    side: Mapped[str | None] = mapped_column(String(8), default=None)
    #: SHA-256 (hex) of the source analysis id, its created time and its inputs
    #: (:func:`app.services.archive.import_key`); None for analyses made here.
    import_key: Mapped[str | None] = mapped_column(String(64), default=None)
    superseded_in_source: Mapped[bool] = mapped_column(Boolean, default=False,
                                                       server_default=false())

    author: Mapped[User] = relationship(foreign_keys=[created_by], lazy="joined")
    if TYPE_CHECKING:
        #: Id of the first analysis that corrects this one (None while it is current);
        #: a read-only column computed by the query (mapped below the class).
        superseded_by: Mapped[int | None]

    @property
    def is_current(self) -> bool:
        """Neither corrected here nor superseded in the archive it was imported from."""
        return self.superseded_by is None and not self.superseded_in_source


class Correction(Base):
    """The one correction of an analysis: the primary key on ``previous_id`` makes a
    second correction of the same analysis fail in the database itself, so a patient's
    history cannot fork, whichever process or thread writes (issue 12)."""

    __tablename__ = "analysis_corrections"

    previous_id: Mapped[int] = mapped_column(ForeignKey("analyses.id"), primary_key=True)
    analysis_id: Mapped[int] = mapped_column(ForeignKey("analyses.id"), unique=True)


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
