"""Alembic environment: uses the caller's connection when given (start-up), else the URL
of ``alembic.ini`` / ``HIPSTRESS_DATABASE_URL`` (the ``alembic`` command line).

On PostgreSQL the migrations run under a transaction-scoped advisory lock of the schema,
so that instances starting together on one database migrate one after the other: the
first upgrades, the others wait and then find the schema at the head revision.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection, create_engine, text

from app.models import Base

config = context.config
target_metadata = Base.metadata


def _url() -> str:
    from app.core.config import get_settings

    url = config.get_main_option("sqlalchemy.url")
    return url if url and "driver://" not in url else get_settings().database_url


#: Advisory lock key space of the migrations (with the schema's name hashed in, so that
#: databases of other schemas, e.g. parallel tests, do not wait for each other).
_LOCK = "SELECT pg_advisory_xact_lock(hashtext('hipstress-migrations:' || current_schema()))"


def _run(connection: Connection) -> None:
    if connection.dialect.name == "postgresql":
        # held until the transaction of the upgrade commits (or rolls back)
        connection.execute(text(_LOCK))
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        # SQLite cannot ALTER most things; batch mode recreates the table instead.
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_offline() -> None:
    context.configure(url=_url(), target_metadata=target_metadata, literal_binds=True,
                      render_as_batch=_url().startswith("sqlite"))
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    conn = config.attributes.get("connection")
    if conn is not None:
        _run(conn)
        return
    engine = create_engine(_url(), hide_parameters=True)
    with engine.connect() as connection:
        _run(connection)
        connection.commit()
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
