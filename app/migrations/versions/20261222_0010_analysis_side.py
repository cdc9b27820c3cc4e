"""analyses.side: the analysed hip is a property of each analysis, not of the patient

Existing analyses get their patient's recorded side (left or right); analyses without a
patient, or of a patient without a recorded side, keep None ("side not recorded": pictures
in the model's right-hip convention, as before).

Revision ID: 0010_analysis_side
Revises: 0007_login_throttle
Create Date: 2026-12-22 03:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010_analysis_side"
down_revision: str | None = "0007_login_throttle"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.add_column(sa.Column("side", sa.String(length=8), nullable=True))
    # One correlated UPDATE, the same SQL on SQLite and PostgreSQL; only the two values
    # a patient's side could hold are copied.
    op.execute(
        "UPDATE analyses SET side = (SELECT patients.side FROM patients "
        "WHERE patients.id = analyses.patient_id) "
        "WHERE patient_id IS NOT NULL AND EXISTS (SELECT 1 FROM patients "
        "WHERE patients.id = analyses.patient_id AND patients.side IN ('left', 'right'))")


def downgrade() -> None:
    with op.batch_alter_table("analyses", schema=None) as batch_op:
        batch_op.drop_column("side")
