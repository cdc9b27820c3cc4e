"""patients.identifier_key: MRNs unique without case and surrounding blanks

``identifier_key`` = NFC-normalised, trimmed, case-folded identifier, with a unique index.
Existing clashes (``case-a`` and ``CASE-A`` stored before this migration) do not fail the
upgrade, because the records and their analyses must stay as they are: the oldest record
(lowest id) gets the plain key; each later one gets ``<key>`` + U+001F + ``<id>`` (a
control character, which no identifier may contain, so it never equals a real key), and
the migration logs a warning listing the ids so that an administrator can merge or
rename them. New records with a clashing MRN are refused (409).

Revision ID: 0007_mrn_casefold
Revises: 0006
Create Date: 2026-12-16 16:00:00
"""

import logging
import unicodedata
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007_mrn_casefold"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_log = logging.getLogger("alembic.runtime.migration")


def _key(identifier: str) -> str:
    # Frozen copy of app.models.patient.identifier_key (migrations must not change with
    # the application code).
    return unicodedata.normalize("NFC", identifier.strip()).casefold()


def upgrade() -> None:
    with op.batch_alter_table("patients") as batch_op:
        batch_op.add_column(sa.Column("identifier_key", sa.String(length=200), nullable=True))
    patients = sa.table("patients", sa.column("id", sa.Integer()),
                        sa.column("identifier", sa.String()),
                        sa.column("identifier_key", sa.String()))
    bind = op.get_bind()
    first: dict[str, int] = {}
    clashes: dict[str, list[int]] = {}
    rows = bind.execute(sa.select(patients.c.id, patients.c.identifier)
                        .order_by(patients.c.id)).all()
    for pid, identifier in rows:
        key = _key(identifier)
        if key in first:
            clashes.setdefault(key, [first[key]]).append(pid)
            key = f"{key}\x1f{pid}"
        else:
            first[key] = pid
        bind.execute(patients.update().where(patients.c.id == pid)
                     .values(identifier_key=key))
    with op.batch_alter_table("patients") as batch_op:
        batch_op.alter_column("identifier_key", existing_type=sa.String(length=200),
                              nullable=False)
        batch_op.create_unique_constraint("uq_patients_identifier_key", ["identifier_key"])
    if clashes:
        groups = "; ".join(", ".join(str(i) for i in ids) for ids in clashes.values())
        _log.warning("%d identifiers (MRNs) are used by several patients when case and "
                     "surrounding blanks are ignored; kept, the oldest record keeps the "
                     "identifier, merge or rename the others (patient ids: %s)",
                     len(clashes), groups)


def downgrade() -> None:
    with op.batch_alter_table("patients") as batch_op:
        batch_op.drop_constraint("uq_patients_identifier_key", type_="unique")
        batch_op.drop_column("identifier_key")
