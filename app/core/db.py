"""Database engine, sessions and schema migrations.

One :class:`Database` per application (``app.state.db``). SQLite gets the pragmas that make
it a good embedded store (WAL journal, foreign keys, ``synchronous=NORMAL``); PostgreSQL is
used as is. The schema is owned by the Alembic migrations in :mod:`app.migrations`, which
:meth:`Database.migrate` applies at start-up.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any, TypeVar

from fastapi.requests import HTTPConnection
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DisconnectionError
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

__all__ = ["Database", "get_session", "get_database", "migrations_dir", "alembic_config",
           "private_dir", "HeldCommits", "holding_commits"]

T = TypeVar("T")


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


class _DeferrableSession(Session):
    """A session whose ``commit`` only flushes while ``info["defer_commit"]`` is set: the
    request's transaction is committed by :class:`HeldCommits` once the response exists
    (so a request that fails, even while its response is serialised, stores nothing)."""

    def commit(self) -> None:
        if self.info.get("defer_commit"):
            self.flush()
            return
        super().commit()


class HeldCommits:
    """The database sessions of one request, whose commits wait for its response.

    :func:`get_session` registers its session here while :func:`holding_commits` is
    active; the caller (:mod:`app.core.idempotency`) then commits them with
    :meth:`commit` (after adding to them what must be stored in the same transaction, the
    response of an ``Idempotency-Key``) or discards them with :meth:`rollback`.
    """

    def __init__(self) -> None:
        self.sessions: list[Session] = []

    def add(self, session: Session) -> None:
        session.info["defer_commit"] = True
        self.sessions.append(session)

    def commit(self) -> None:
        """Commit and close every held session (in the order they were opened)."""
        try:
            for session in self.sessions:
                session.info.pop("defer_commit", None)
                session.commit()
        finally:
            self.close()

    def rollback(self) -> None:
        """Discard what the request did and close its sessions."""
        self.close()

    def close(self) -> None:
        for session in self.sessions:
            session.info.pop("defer_commit", None)
            session.close()  # rolls back what is not committed
        self.sessions.clear()


_held: ContextVar[HeldCommits | None] = ContextVar("hipstress_held_commits", default=None)


@contextmanager
def holding_commits() -> Iterator[HeldCommits]:
    """Within this context (one request), :func:`get_session` sessions commit only
    through the :class:`HeldCommits` yielded."""
    held = HeldCommits()
    token = _held.set(held)
    try:
        yield held
    finally:
        _held.reset(token)


class _SerialWriteSession(_DeferrableSession):
    """A session that takes the database's write lock from its first flush to the end of
    its transaction (SQLite only).

    SQLite allows one writer at a time; a second writer gets ``SQLITE_BUSY`` and its busy
    handler sleeps in steps of up to 100 ms, which under concurrent load gives latency
    tails of seconds. Queueing the writers of this process on a lock instead lets each
    start the moment the previous one commits. (Python's sqlite3 opens the transaction
    only at the first write, so readers are never blocked.)
    """

    write_lock: threading.Lock

    def _has_writes(self) -> bool:
        return bool(self.new or self.dirty or self.deleted)

    def _take(self) -> None:
        if not self.info.get("_holds_write_lock"):
            if not self.write_lock.acquire(timeout=30):
                raise TimeoutError("database write lock not obtained within 30 s")
            self.info["_holds_write_lock"] = True

    def _release(self) -> None:
        if self.info.pop("_holds_write_lock", False):
            self.write_lock.release()

    def flush(self, objects: Any = None) -> None:
        if self._has_writes():
            self._take()
        try:
            super().flush(objects)
        except BaseException:
            self.rollback()
            raise

    def execute(self, statement: Any, *args: Any, **kwargs: Any) -> Any:
        if getattr(statement, "is_dml", False):  # INSERT/UPDATE/DELETE outside a flush
            self._take()
        return super().execute(statement, *args, **kwargs)

    def commit(self) -> None:
        if self.info.get("defer_commit"):  # the write lock is kept until the real commit
            self.flush()
            return
        try:
            super().commit()
        finally:
            self._release()

    def rollback(self) -> None:
        try:
            super().rollback()
        finally:
            self._release()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._release()


def private_dir(path: Path) -> None:
    """Create ``path`` (and missing parents) readable by this user only (0700).

    A directory that already exists keeps its mode: it may be shared on purpose (e.g.
    the working directory), and the files inside are private anyway.
    """
    if not path.exists():
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(path, 0o700)  # mkdir's mode is reduced by the umask


def _private_sqlite_file(database: str) -> None:
    """Create the SQLite file 0600 before SQLite opens it (tightening an existing one).

    SQLite gives its ``-wal`` and ``-shm`` files the mode of the database file, so they
    are private too; without this the files would get the umask's 0644 and patient data
    would be readable by every local account.
    """
    path = Path(database)
    private_dir(path.parent)
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o600)
    os.close(fd)
    os.chmod(path, 0o600)
    for suffix in ("-wal", "-shm", "-journal"):
        side = Path(database + suffix)
        if side.exists():
            os.chmod(side, 0o600)


def _sqlite_pragmas(dbapi_conn: Any, _record: Any, *, autocheckpoint: bool = True) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    # In WAL mode a commit is durable across application and OS crashes only once the
    # WAL is synced: NORMAL syncs it at checkpoints, not at every commit, so a power cut
    # may lose the last transactions (never corrupt the database); an application crash
    # loses nothing.
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute("PRAGMA busy_timeout=10000")
    if not autocheckpoint:  # the Checkpointer thread does it
        cur.execute("PRAGMA wal_autocheckpoint=0")
    cur.close()


class _Checkpointer(threading.Thread):
    """Copies the WAL into the database file every ``period`` seconds, off the request
    path.

    By default the commit that fills the WAL past 1000 pages runs the checkpoint itself:
    it copies the pages and fsyncs the database file while holding the write lock, and
    since SQLite work runs on the event loop, every request in flight waits (measured by
    bench/bench_api.py: a COMMIT of 10-30 ms every few hundred). A PASSIVE checkpoint
    from this thread (its own connection; sqlite3 releases the GIL) blocks neither
    writers nor readers.
    """

    def __init__(self, database: str, period: float = 0.5) -> None:
        super().__init__(name="sqlite-checkpoint", daemon=True)
        self.database = database
        self.period = period
        self.stopping = threading.Event()

    def run(self) -> None:
        import sqlite3

        conn = sqlite3.connect(self.database, timeout=1, check_same_thread=False)
        try:
            while not self.stopping.wait(self.period):
                try:
                    conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
                except sqlite3.Error:  # busy or locked: the next round will do
                    pass
            conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
        finally:
            conn.close()

    def stop(self) -> None:
        self.stopping.set()
        self.join(5)


#: A PostgreSQL connection idle for longer than this [s] is pinged before it is used
#: (a network device may have dropped it silently); a busy pool reuses its connections
#: within milliseconds and so pings none.
PING_IDLE_S = 1.0


def _checked_in(_dbapi_conn: Any, record: Any) -> None:
    record.info["checked_in_at"] = time.monotonic()


def _check_alive(dbapi_conn: Any, record: Any, _proxy: Any) -> None:
    """Pool ``checkout`` hook in place of a pre-ping per checkout (a round trip each).

    - An idle connection has nothing to read: if its socket is readable, the server has
      closed it or sent its last words (a restart, ``pg_terminate_backend``, an idle
      timeout) — found by a zero-timeout poll, no round trip.
    - One idle for ``PING_IDLE_S`` is pinged as well (a silently dropped connection).

    A dead one raises ``DisconnectionError``, on which the pool opens a new connection
    (SQLAlchemy's documented pessimistic disconnect handling).
    """
    try:
        readable = bool(select.select([dbapi_conn.fileno()], [], [], 0)[0])
    except (OSError, ValueError) as exc:  # closed descriptor
        raise DisconnectionError() from exc
    if readable:
        raise DisconnectionError()
    if time.monotonic() - record.info.get("checked_in_at", 0.0) < PING_IDLE_S:
        return
    try:
        with dbapi_conn.cursor() as cur:
            cur.execute("SELECT 1")  # the request's statements follow in its transaction
    except Exception as exc:  # noqa: BLE001 - any failure means: not usable
        raise DisconnectionError() from exc


def _connected(session: Session, _transaction: Any, _connection: Any) -> None:
    session.info["_connected"] = True


def _released(session: Session, transaction: Any) -> None:
    if transaction.parent is None:
        session.info.pop("_connected", None)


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
        kwargs: dict[str, Any] = {}
        if self.is_sqlite:
            if u.database and u.database != ":memory:" and not u.database.startswith(
                    "file:"):
                _private_sqlite_file(u.database)
            kwargs["connect_args"] = {"check_same_thread": False, "timeout": 10}
            kwargs["pool_size"] = 40
            kwargs["max_overflow"] = 10
        else:
            # More connections than worker threads (anyio's 40): a thread never waits for
            # a connection held by a request that waits for a thread (measured: 50
            # clients stalled one process with 10 + 20). Overflow ones close when idle.
            kwargs["pool_size"] = 10
            kwargs["max_overflow"] = 35
            # No ping per checkout (a round trip per request): _check_alive finds closed
            # connections without one. A connection dropped while in use fails its
            # request, and SQLAlchemy then replaces every older connection of the pool.
            kwargs["pool_recycle"] = 1800
        # Error messages (and so logs) must not carry the statement's parameters: they
        # hold names, MRNs and user names (``[parameters: ...]`` in SQLAlchemy errors).
        kwargs["hide_parameters"] = True
        self.engine: Engine = create_engine(url, **kwargs)
        self._checkpointer: _Checkpointer | None = None
        if self.is_sqlite:
            event.listen(self.engine, "connect", self._on_sqlite_connect)
        else:
            event.listen(self.engine, "connect", _checked_in)  # a new one is alive
            event.listen(self.engine, "checkin", _checked_in)
            event.listen(self.engine, "checkout", _check_alive)
        self.session_factory: sessionmaker[Session]
        if self.is_sqlite:
            cls = type("SerialWriteSession", (_SerialWriteSession,),
                       {"write_lock": threading.Lock()})
            self.session_factory = sessionmaker(self.engine, class_=cls,
                                                expire_on_commit=False)
        else:
            self.session_factory = sessionmaker(self.engine, class_=_DeferrableSession,
                                                expire_on_commit=False)
        # Whether a session holds a connection (a transaction begun on it), so that
        # get_session knows when closing it needs I/O (a rollback).
        event.listen(self.session_factory, "after_begin", _connected)
        event.listen(self.session_factory, "after_transaction_end", _released)
        from app.core.stored_text import check_flush

        # No row breaking the text rules reaches the database (app.core.stored_text).
        event.listen(self.session_factory, "before_flush", check_flush)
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

    async def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """Run blocking database work from async code.

        SQLite calls take microseconds on a local file, and handing them to worker
        threads costs more (thread wake-ups, GIL hand-overs) than it saves, so they run
        inline; PostgreSQL work, which waits on the network, goes to the thread pool.
        """
        if self.is_sqlite and _held.get() is None:
            return fn(*args, **kwargs)
        # With commits held (HeldCommits), another request's session may hold SQLite's
        # write lock until its response is committed, which needs the event loop: a
        # wait for that lock must not block the loop.
        return await run_in_threadpool(fn, *args, **kwargs)

    def ping(self) -> bool:
        """Whether the database answers a trivial query."""
        try:
            with self.engine.connect() as conn:
                conn.execute(text("SELECT 1"))
            return True
        except Exception:  # noqa: BLE001 - readiness must report, not raise
            return False

    def _on_sqlite_connect(self, dbapi_conn: Any, record: Any) -> None:
        _sqlite_pragmas(dbapi_conn, record, autocheckpoint=self._checkpointer is None)

    def start_checkpointer(self) -> None:
        """SQLite file: checkpoint the WAL in a background thread rather than in the
        commits of requests (:class:`_Checkpointer`); a server does this at start-up.
        No-op for PostgreSQL and in-memory databases."""
        database = make_url(self.url).database
        if (not self.is_sqlite or self._checkpointer is not None or not database
                or database == ":memory:" or database.startswith("file:")):
            return
        self._checkpointer = _Checkpointer(database)
        self._checkpointer.start()
        self.engine.dispose()  # pooled connections reopen without the autocheckpoint

    def dispose(self) -> None:
        """Close every pooled connection (and stop the checkpoint thread)."""
        if self._checkpointer is not None:
            self._checkpointer.stop()
            self._checkpointer = None
        self.engine.dispose()


def get_database(conn: HTTPConnection) -> Database:
    """The application's :class:`Database` (``app.state.db``)."""
    db: Database = conn.app.state.db
    return db


async def get_session(conn: HTTPConnection) -> AsyncIterator[Session]:
    """FastAPI dependency: one ORM session per request, closed afterwards.

    Routes commit explicitly (through the services); anything uncommitted is rolled
    back when the request ends. Creating a session does no I/O (the connection is taken
    at the first query), so only the close may go through :meth:`Database.run`.
    """
    db = get_database(conn)
    if not db.is_migrated:
        await run_in_threadpool(db.migrate)
    session = db.session_factory()
    held = _held.get()
    if held is not None:  # committed or rolled back with the response (HeldCommits)
        held.add(session)
        yield session
        return
    try:
        yield session
    finally:
        if session.info.get("_connected"):  # a rollback to send (PostgreSQL: a thread)
            await db.run(session.close)
        else:  # committed or never connected: closing does no I/O
            session.close()
