"""patients.name_search: accent- and case-insensitive name search

Revision ID: 0004
Revises: 0003_provenance
Create Date: 2026-12-13 09:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from app.core.text import search_key

revision: str = "0004"
down_revision: str | None = "0003_provenance"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_patients = sa.table("patients", sa.column("id", sa.Integer()),
                     sa.column("name", sa.String()), sa.column("name_search", sa.String()))


def upgrade() -> None:
    with op.batch_alter_table("patients", schema=None) as batch_op:
        batch_op.add_column(sa.Column("name_search", sa.String(length=400), nullable=True))
    # Backfill in Python: neither database can strip accents the same way in SQL.
    conn = op.get_bind()
    rows = conn.execute(sa.select(_patients.c.id, _patients.c.name)
                        .where(_patients.c.name.is_not(None))).all()
    for pid, name in rows:
        conn.execute(_patients.update().where(_patients.c.id == pid)
                     .values(name_search=search_key(name)))


def downgrade() -> None:
    with op.batch_alter_table("patients", schema=None) as batch_op:
        batch_op.drop_column("name_search")
