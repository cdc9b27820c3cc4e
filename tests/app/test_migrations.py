"""The Alembic migrations build exactly the schema of the ORM models (``alembic check``),
on SQLite and PostgreSQL, and downgrade cleanly."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from app.core.db import Database, alembic_config
from app.models import Base
from tests.conftest import make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_models_match_migrations(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    try:
        Database(url).migrate()
        engine = create_engine(url)
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diff = compare_metadata(ctx, Base.metadata)
            assert diff == [], diff
            tables = set(inspect(conn).get_table_names())
        assert {"users", "api_keys", "patients", "analyses", "audit_events",
                "alembic_version"} <= tables
        command.check(alembic_config(url))  # the same as `alembic check` on the CLI
        command.downgrade(alembic_config(url), "base")
        with engine.connect() as conn:
            assert set(inspect(conn).get_table_names()) <= {"alembic_version"}
        engine.dispose()
    finally:
        if schema is not None:
            schema.drop()


def test_migrate_is_idempotent(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'x.db'}"
    Database(url).migrate()
    db = Database(url)
    db.migrate()  # a second start on the same file changes nothing
    assert db.is_migrated and db.ping()
    with db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    db.dispose()


def test_alembic_files_are_package_data() -> None:
    import tomllib

    root = Path(__file__).resolve().parents[2]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())
    patterns = cfg["tool"]["setuptools"]["package-data"]["*"]
    assert "*.mako" in patterns and "*.ini" in patterns
    assert (root / "app" / "migrations" / "script.py.mako").exists()
    assert (root / "app" / "migrations" / "versions" / "__init__.py").exists()
