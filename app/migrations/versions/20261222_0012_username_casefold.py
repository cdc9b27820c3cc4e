"""users.username_key: user names unique without case and surrounding blanks

``username_key`` = NFC-normalised, trimmed, case-folded user name, with a unique
constraint (the login throttle already counted ``Admin`` and ``admin`` as one account).

Existing clashes (``ana`` and ``ANA`` created before this migration) stop the upgrade
with a message listing them, and nothing is changed: two accounts must not silently
become one (their passwords, roles and audit trails differ), and renaming one is the
administrator's decision. Rename (or delete) one account of each pair, e.g.
``UPDATE users SET username = 'ana2' WHERE id = 7``, then start again.

Revision ID: 0012_username_casefold
Revises: 0011_import_history
Create Date: 2026-12-22 03:00:00
"""

import unicodedata
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0012_username_casefold"
down_revision: str | None = "0011_import_history"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _key(username: str) -> str:
    # Frozen copy of app.models.user.username_key (migrations must not change with the
    # application code).
    return unicodedata.normalize("NFC", username.strip()).casefold()


class UsernameClash(RuntimeError):
    """User names that differ only in case (or blanks): the upgrade cannot proceed."""


def upgrade() -> None:
    users = sa.table("users", sa.column("id", sa.Integer()),
                     sa.column("username", sa.String()),
                     sa.column("username_key", sa.String()))
    bind = op.get_bind()
    rows = bind.execute(sa.select(users.c.id, users.c.username).order_by(users.c.id)).all()
    groups: dict[str, list[tuple[int, str]]] = {}
    for uid, name in rows:
        groups.setdefault(_key(name), []).append((uid, name))
    clashes = [g for g in groups.values() if len(g) > 1]
    if clashes:
        listed = "; ".join(", ".join(f"#{uid} {name!r}" for uid, name in g)
                           for g in clashes)
        raise UsernameClash(
            f"{len(clashes)} user name(s) differ only in case or surrounding blanks and "
            f"would become one account: {listed}. Nothing was changed. Rename one account "
            "of each group (e.g. UPDATE users SET username = 'new-name' WHERE id = <id>) "
            "and start again.")
    with op.batch_alter_table("users") as batch_op:
        batch_op.add_column(sa.Column("username_key", sa.String(length=200), nullable=True))
    for uid, name in rows:
        bind.execute(users.update().where(users.c.id == uid).values(username_key=_key(name)))
    with op.batch_alter_table("users") as batch_op:
        batch_op.alter_column("username_key", existing_type=sa.String(length=200),
                              nullable=False)
        batch_op.create_unique_constraint("uq_users_username_key", ["username_key"])


def downgrade() -> None:
    with op.batch_alter_table("users") as batch_op:
        batch_op.drop_constraint("uq_users_username_key", type_="unique")
        batch_op.drop_column("username_key")
