"""analysis_corrections: at most one correction per analysis (no forked histories)

Existing forks (two corrections of one analysis, possible before this table) are kept as
they are — analyses are never changed — and the first correction of each is recorded as
the current line; the migration logs how many analyses had more than one.

Revision ID: 0006
Revises: 0004
Create Date: 2026-12-16 15:20:00
"""

import logging
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "analysis_corrections",
        sa.Column("previous_id", sa.Integer(), sa.ForeignKey("analyses.id"), primary_key=True),
        sa.Column("analysis_id", sa.Integer(), sa.ForeignKey("analyses.id"), nullable=False,
                  unique=True),
    )
    op.execute(
        "INSERT INTO analysis_corrections (previous_id, analysis_id) "
        "SELECT previous_id, MIN(id) FROM analyses WHERE previous_id IS NOT NULL "
        "GROUP BY previous_id"
    )
    forks = op.get_bind().scalar(sa.text(
        "SELECT COUNT(*) FROM (SELECT previous_id FROM analyses WHERE previous_id IS NOT "
        "NULL GROUP BY previous_id HAVING COUNT(*) > 1) AS f"))
    if forks:
        logging.getLogger("alembic.runtime.migration").warning(
            "%d analyses have more than one correction (made before this migration); the "
            "first correction of each is taken as current", forks)


def downgrade() -> None:
    op.drop_table("analysis_corrections")
