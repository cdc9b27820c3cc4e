"""Migration 0012_username_casefold on SQLite and PostgreSQL: existing accounts keep
their names and get their case-folded key; names that differ only in case stop the
upgrade with a message listing them, and nothing is changed until one is renamed."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from sqlalchemy import create_engine, inspect, text

from app.core.db import alembic_config
from tests.conftest import make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_clashes_stop_the_upgrade_until_renamed(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    try:
        command.upgrade(alembic_config(url), "0007_login_throttle")
        engine = create_engine(url)
        with engine.begin() as conn:
            for name in ("Ana", "bob", "ANA", "Žiga"):
                conn.execute(text(
                    "INSERT INTO users (username, role, is_active, is_service, "
                    "must_change_password, created_at) VALUES (:n, 'clinician', true, "
                    "false, false, CURRENT_TIMESTAMP)"), {"n": name})
        with pytest.raises(RuntimeError, match=r"#1 'Ana', #3 'ANA'.*Nothing was changed"):
            command.upgrade(alembic_config(url), "head")
        with engine.connect() as conn:
            assert "username_key" not in {c["name"] for c in inspect(conn).get_columns("users")}
            assert conn.execute(text("SELECT count(*) FROM users")).scalar() == 4
        with engine.begin() as conn:
            conn.execute(text("UPDATE users SET username = 'ana2' WHERE id = 3"))
        command.upgrade(alembic_config(url), "head")
        with engine.connect() as conn:
            rows = conn.execute(text("SELECT username, username_key FROM users ORDER BY id")
                                ).all()
        assert [tuple(r) for r in rows] == [("Ana", "ana"), ("bob", "bob"),
                                            ("ana2", "ana2"), ("Žiga", "žiga")]
        with engine.begin() as conn, pytest.raises(Exception, match="(?i)unique"):
            conn.execute(text(
                "INSERT INTO users (username, username_key, role, is_active, is_service, "
                "must_change_password, created_at) VALUES ('BOB', 'bob', 'clinician', "
                "true, false, false, CURRENT_TIMESTAMP)"))
        engine.dispose()
    finally:
        if schema is not None:
            schema.drop()
