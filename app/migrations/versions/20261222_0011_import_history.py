"""analyses.import_key and analyses.superseded_in_source: an import keeps a record's
history (a superseded analysis stays superseded, the same file is not imported twice)

Revision ID: 0011_import_history
Revises: 0007_login_throttle
Create Date: 2026-12-22 02:40:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011_import_history"
down_revision: str | None = "0007_login_throttle"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Existing rows: not imported with a key (None), not superseded in a source archive.
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.add_column(sa.Column("import_key", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("superseded_in_source", sa.Boolean(), nullable=False,
                                      server_default=sa.false()))
        batch_op.create_index("uq_analyses_patient_import_key",
                              ["patient_id", "import_key"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.drop_index("uq_analyses_patient_import_key")
        batch_op.drop_column("superseded_in_source")
        batch_op.drop_column("import_key")
