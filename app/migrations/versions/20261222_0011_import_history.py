"""analyses.import_key and analyses.superseded_in_source: an import keeps a record's
history (a superseded analysis stays superseded, the same file is not imported twice)

Revision ID: 0011_import_history
Revises: 0010_analysis_side
Create Date: 2026-12-22 02:40:00
"""

import hashlib
import json
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from alembic import op

revision: str = "0011_import_history"
down_revision: str | None = "0010_analysis_side"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _import_key(source_id: Any, created_at: Any, inputs: Any) -> str:
    """A frozen copy of app.services.archive_history.import_key (as of this revision)."""
    when = None
    if isinstance(created_at, str) and created_at:
        dt = datetime.fromisoformat(created_at)
        when = (dt if dt.tzinfo else dt.replace(tzinfo=UTC)).astimezone(UTC).isoformat()
    given = {k: v for k, v in inputs.items() if v is not None}
    text = json.dumps({"id": source_id, "created_at": when, "inputs": given},
                      sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _backfill() -> None:
    # Analyses imported before this revision get their key, so that their file imported
    # again is recognised; where the same file was imported twice already (the bug this
    # revision fixes), only the first keeps it (the key is unique per patient). Whether
    # a file was superseded was not recorded then: those stay as they are.
    t = sa.table("analyses", sa.column("id", sa.Integer), sa.column("patient_id", sa.Integer),
                 sa.column("created_by", sa.Integer), sa.column("inputs", sa.JSON),
                 sa.column("provenance", sa.JSON), sa.column("import_key", sa.String))
    conn = op.get_bind()
    rows = conn.execute(sa.select(t.c.id, t.c.patient_id, t.c.created_by, t.c.inputs,
                                  t.c.provenance).where(t.c.provenance.is_not(None))
                        .order_by(t.c.id))
    seen: set[tuple[Any, ...]] = set()
    updates = []
    for aid, patient_id, created_by, inputs, prov in rows:
        if not isinstance(prov, dict) or not isinstance(inputs, dict):
            continue
        try:
            key = _import_key(prov.get("original_id"), prov.get("original_created_at"),
                              inputs)
        except ValueError:  # a date that does not parse: no key
            continue
        scope = (patient_id, key) if patient_id is not None else (None, created_by, key)
        if scope not in seen:
            seen.add(scope)
            updates.append({"aid": aid, "key": key})
    if updates:
        conn.execute(t.update().where(t.c.id == sa.bindparam("aid"))
                     .values(import_key=sa.bindparam("key")), updates)


def upgrade() -> None:
    # Existing rows: not superseded in a source archive; imported ones get their key.
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.add_column(sa.Column("import_key", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("superseded_in_source", sa.Boolean(), nullable=False,
                                      server_default=sa.false()))
    _backfill()
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.create_index("uq_analyses_patient_import_key",
                              ["patient_id", "import_key"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.drop_index("uq_analyses_patient_import_key")
        batch_op.drop_column("superseded_in_source")
        batch_op.drop_column("import_key")
