"""batch_runs and batch_run_rows: a stored batch file and its stored rows, so that
``batch --store`` resumes after a crash without duplicates

Revision ID: 0013_batch_runs
Revises: 0012_username_casefold
Create Date: 2026-12-22 03:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from app.models.base import UTCDateTime

revision: str = "0013_batch_runs"
down_revision: str | None = "0012_username_casefold"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "batch_runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("file_sha256", sa.String(64), nullable=False),
        sa.Column("file_name", sa.String(255), nullable=False),
        sa.Column("channel", sa.String(16), nullable=False),
        sa.Column("rows_good", sa.Integer(), nullable=False),
        sa.Column("rows_stored", sa.Integer(), nullable=False),
        sa.Column("started_at", UTCDateTime(), nullable=False),
        sa.Column("finished_at", UTCDateTime(), nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_batch_runs"),
        sa.ForeignKeyConstraint(["user_id"], ["users.id"], name="fk_batch_runs_user_id_users"),
        sa.UniqueConstraint("user_id", "file_sha256", name="uq_batch_runs_user_file"),
    )
    op.create_table(
        "batch_run_rows",
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("row", sa.Integer(), nullable=False),
        sa.Column("analysis_id", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("run_id", "row", name="pk_batch_run_rows"),
        sa.ForeignKeyConstraint(["run_id"], ["batch_runs.id"],
                                name="fk_batch_run_rows_run_id_batch_runs"),
        sa.ForeignKeyConstraint(["analysis_id"], ["analyses.id"],
                                name="fk_batch_run_rows_analysis_id_analyses"),
        sa.UniqueConstraint("analysis_id", name="uq_batch_run_rows_analysis_id"),
    )


def downgrade() -> None:
    op.drop_table("batch_run_rows")
    op.drop_table("batch_runs")
