"""Batch runs: a series of hips from a CSV or XLSX table, one output row per input row.

Shared by the ``/batch`` page and ``hipstress batch``. A bad row (text in a number
column, a value out of range, a missing value, a hip outside the model's validity) gets
``status = "error"`` and the message the form and the API give; it never sinks the file.
A file that cannot be read as a table raises :class:`BatchFileError`.

Rows without a necrosis are computed together by :func:`hipmodel.analyse_batch` (bit for
bit the numbers of :func:`hipmodel.analyse_hip`) and read with the same
:func:`hipmodel.indices.read_hip`; rows with a necrosis, and the rare rows the vectorised
model marks invalid (to get the model's own message), go through the one-hip path
:func:`app.services.compute.compute`. Every good row therefore equals
``hipstress analyse --json`` for the same hip.

Input columns (header row first, names case-insensitive): ``identifier``, ``group`` and
``side`` (optional text; ``side`` is the analysed hip, left or right),
``l_mm, c_mm, h_mm, z_mm, x_mm, r_mm, ce_deg`` (required), ``weight_kg`` and
``necrosis_theta_deg, necrosis_phi_deg, necrosis_size_deg`` (optional); any further
column is carried through to the output unchanged. Blank rows are skipped.

Output columns: :data:`HEAD_COLUMNS`, :data:`RESULT_COLUMNS`, :data:`READING_COLUMNS`
(``analysis_id, patient_id`` when stored), the file's input columns as read, then the
carried-through columns.

The subjects: :mod:`~app.services.batch.columns` (limits, columns,
:class:`BatchFileError`), :mod:`~app.services.batch.reading` (CSV / XLSX to a
:class:`Table`), :mod:`~app.services.batch.parsing` (cells and columns checked),
:mod:`~app.services.batch.rows` (:class:`BatchRow`, :class:`BatchRun`),
:mod:`~app.services.batch.run` (:func:`run_batch`), :mod:`~app.services.batch.writers`
(CSV / XLSX output) and :mod:`~app.services.batch.store` (:func:`store_rows`: resumable,
in transactions of :data:`CHUNK_ROWS` rows, one run per file and user).
"""

from __future__ import annotations

from app.services.batch.columns import (
    HEAD_COLUMNS,
    MAX_BYTES,
    MAX_ROWS,
    MAX_STORE_ROWS,
    OPTIONAL,
    REQUIRED,
    RESULT_COLUMNS,
    BatchFileError,
)
from app.services.batch.columns import READING_COLUMNS as READING_COLUMNS  # not in __all__
from app.services.batch.parsing import parse_number
from app.services.batch.reading import Table, read_table
from app.services.batch.rows import BatchRow, BatchRun
from app.services.batch.run import hip_inputs, run_batch
from app.services.batch.store import CHUNK_ROWS, StoreSummary, file_digest, store_rows
from app.services.batch.writers import write_csv, write_table, write_xlsx

__all__ = [
    "MAX_ROWS",
    "MAX_BYTES",
    "MAX_STORE_ROWS",
    "REQUIRED",
    "OPTIONAL",
    "RESULT_COLUMNS",
    "HEAD_COLUMNS",
    "BatchFileError",
    "Table",
    "BatchRow",
    "BatchRun",
    "StoreSummary",
    "read_table",
    "run_batch",
    "parse_number",
    "hip_inputs",
    "write_csv",
    "write_xlsx",
    "write_table",
    "store_rows",
    "file_digest",
    "CHUNK_ROWS",
]
