"""Database engine, sessions and schema migrations.

One :class:`Database` per application (``app.state.db``). SQLite gets the pragmas that make
it a good embedded store (WAL journal, foreign keys, ``synchronous=NORMAL``); PostgreSQL is
used as is. The schema is owned by the Alembic migrations in :mod:`app.migrations`, which
:meth:`Database.migrate` applies at start-up.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fastapi.requests import HTTPConnection
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

__all__ = ["Database", "get_session", "get_database", "migrations_dir", "alembic_config"]


def migrations_dir() -> Path:
    """Directory of the Alembic environment shipped inside the package."""
    return Path(__file__).resolve().parents[1] / "migrations"


def alembic_config(url: str) -> Any:
    """An Alembic ``Config`` for ``url`` that needs no ``alembic.ini`` on disk."""
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(migrations_dir()))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    # Durable across application crashes; a power cut may lose the last transactions.
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute("PRAGMA busy_timeout=10000")
    cur.close()


class Database:
    """Engine and session factory for one database URL.

    Parameters
    ----------
    url : str
        SQLAlchemy URL (``sqlite:///path`` or ``postgresql+psycopg://...``).
    """

    def __init__(self, url: str) -> None:
        self.url = url
        u = make_url(url)
        self.is_sqlite = u.get_backend_name() == "sqlite"
        kwargs: dict[str, Any] = {"pool_pre_ping": not self.is_sqlite}
        if self.is_sqlite:
            if u.database and u.database != ":memory:":
                Path(u.database).parent.mkdir(parents=True, exist_ok=True)
            kwargs["connect_args"] = {"check_same_thread": False, "timeout": 10}
            kwargs["pool_size"] = 40
            kwargs["max_overflow"] = 10
        else:
            kwargs["pool_size"] = 10
            kwargs["max_overflow"] = 20
        self.engine: Engine = create_engine(url, **kwargs)
        if self.is_sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self.session_factory = sessionmaker(self.engine, expire_on_commit=False)
        self._migrated = False
        self._lock = threading.Lock()

    def migrate(self) -> None:
        """Bring the schema to the newest Alembic revision (idempotent)."""
        with self._lock:
            if self._migrated:
                return
            from alembic import command

            cfg = alembic_config(self.url)
            with self.engine.begin() as conn:
                cfg.attributes["connection"] = conn
                command.upgrade(cfg, "head")
            self._migrated = True

    @property
    def is_migrated(self) -> bool:
        """Whether :meth:`migrate` has run in this process."""
        return self._migrated

    def session(self) -> Session:
        """A new ORM session (use as a context manager)."""
        if not self._migrated:
            self.migrate()
        return self.session_factory()

    def ping(self) -> bool:
        """Whether the database answers a trivial query."""
        try:
            with self.engine.connect() as conn:
                conn.execute(text("SELECT 1"))
            return True
        except Exception:  # noqa: BLE001 - readiness must report, not raise
            return False

    def dispose(self) -> None:
        """Close every pooled connection."""
        self.engine.dispose()


def get_database(conn: HTTPConnection) -> Database:
    """The application's :class:`Database` (``app.state.db``)."""
    db: Database = conn.app.state.db
    return db


def get_session(conn: HTTPConnection) -> Iterator[Session]:
    """FastAPI dependency: one ORM session per request, closed afterwards.

    Routes commit explicitly (through the services); anything uncommitted is rolled
    back when the request ends.
    """
    with get_database(conn).session() as session:
        yield session
