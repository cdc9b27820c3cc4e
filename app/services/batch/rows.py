"""The results of a batch run: one :class:`BatchRow` per input row, and the
:class:`BatchRun` that lays them out as output columns and records."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from app.services.batch.columns import HEAD_COLUMNS, READING_COLUMNS, RESULT_COLUMNS


@dataclass
class BatchRow:
    """One output row.

    Attributes
    ----------
    row : int
        Row number in the input file (first line = 1: as Excel numbers the rows).
    identifier, group : str or None
    side : str or None
        The analysed hip, ``left`` or ``right`` (the file's ``side`` column), else None.
    status : str
        ``"ok"`` or ``"error"``.
    error : str or None
        Every message of the row, ``"; "``-separated.
    error_field : str or None
        Field of the first message, or the model's reason code (e.g.
        ``"negative_group_tension"``) for a hip outside the model's validity.
    values : dict
        The :data:`RESULT_COLUMNS` of the hip as it is (with a necrosis: of the necrotic
        head, None where it could not be evaluated).
    reading : str or None
        Overall reading (``normal``, ``borderline``, ``dysplastic``, ``at_risk``,
        ``incomplete``).
    basis : str or None
        ``"intact"`` or ``"necrosis"``: which head the values and the reading describe.
    criteria : dict
        Category of each criterion of the reading (``not_evaluated`` when it was not).
    inputs : dict
        Parsed inputs in the clinician's units (the good ones, also on error rows).
    given : list
        The input cells of the file's input columns, as read.
    extra : list
        The carried-through cells, as read.
    note : str or None
        Why the necrotic head could not be evaluated.
    analysis_id, patient_id : int or None
        Set when the row was stored.
    """

    row: int
    identifier: str | None = None
    group: str | None = None
    status: str = "ok"
    error: str | None = None
    error_field: str | None = None
    values: dict[str, float | None] = field(default_factory=dict)
    reading: str | None = None
    basis: str | None = None
    criteria: dict[str, str] = field(default_factory=dict)
    inputs: dict[str, float] = field(default_factory=dict)
    given: list[Any] = field(default_factory=list)
    extra: list[Any] = field(default_factory=list)
    note: str | None = None
    analysis_id: int | None = None
    patient_id: int | None = None
    side: str | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class BatchRun:
    """The rows of a batch run, the file's input columns and the carried-through ones."""

    rows: list[BatchRow]
    input_columns: list[str]
    extra_columns: list[str]
    stored: bool = False

    @property
    def n_ok(self) -> int:
        return sum(r.ok for r in self.rows)

    @property
    def n_error(self) -> int:
        return len(self.rows) - self.n_ok

    def columns(self) -> list[str]:
        """Output column names."""
        cols = [*HEAD_COLUMNS, *RESULT_COLUMNS, *READING_COLUMNS]
        if self.stored:
            cols += ["analysis_id", "patient_id"]
        return cols + self.input_columns + self.extra_columns

    def records(self) -> Iterator[list[Any]]:
        """Output rows (None for an empty cell)."""
        for r in self.rows:
            rec: list[Any] = [r.row, r.identifier, r.group, r.status, r.error, r.error_field]
            rec += [r.values.get(k) for k in RESULT_COLUMNS]
            rec += [r.reading, r.basis, r.note]
            if self.stored:
                rec += [r.analysis_id, r.patient_id]
            yield rec + r.given + r.extra
