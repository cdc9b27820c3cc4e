"""``hipstress backup FILE`` / ``hipstress restore FILE``: an online, consistent copy of
the database and its restore into an empty database (docs/deployment.md).

SQLite uses the sqlite3 online backup API. PostgreSQL uses ``pg_dump``/``pg_restore``
(custom format) when they are on ``PATH``, else a JSON dump of every table read in one
``REPEATABLE READ`` transaction, which restores into either database.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from datetime import date, datetime
from pathlib import Path
from typing import Any

__all__ = ["register", "backup", "restore"]

_JSON_FORMAT = "hipstress-backup-json-1"
_PGDUMP_MAGIC = b"PGDMP"
_SQLITE_MAGIC = b"SQLite format 3\x00"


def register(sub: Any) -> None:
    """Add the ``backup`` and ``restore`` sub-commands."""
    b = sub.add_parser("backup", help="copy the database while the server runs")
    b.add_argument("file", type=Path, help="backup file to write")
    b.add_argument("--database-url", help="default: HIPSTRESS_DATABASE_URL")
    b.add_argument("--format", choices=("auto", "json"), default="auto",
                   help="auto: SQLite file, or pg_dump when on PATH; json: logical dump")
    b.set_defaults(handler=_backup)
    r = sub.add_parser("restore", help="load a backup into an empty database")
    r.add_argument("file", type=Path, help="backup file to read")
    r.add_argument("--database-url", help="default: HIPSTRESS_DATABASE_URL")
    r.set_defaults(handler=_restore)


def _url(args: Any) -> str:
    if args.database_url:
        return str(args.database_url)
    from app.core.config import get_settings

    return get_settings().database_url


def _backup(args: Any) -> int:
    kind = backup(_url(args), args.file, force_json=args.format == "json")
    print(f"backup written to {args.file} ({kind})")
    return 0


def _restore(args: Any) -> int:
    try:
        restore(_url(args), args.file)
    except ValueError as exc:
        print(f"hipstress restore: {exc}", file=sys.stderr)
        return 2
    print(f"restored {args.file}")
    return 0


def _libpq(url: str) -> tuple[str, dict[str, str]]:
    """A libpq URI for pg_dump/pg_restore, with the password in the environment (not on
    the command line, where other users could read it)."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    env = dict(os.environ)
    if u.password:
        env["PGPASSWORD"] = str(u.password)
    return u.set(drivername="postgresql", password=None).render_as_string(
        hide_password=False), env


def _search_path_schema(url: str) -> str | None:
    from sqlalchemy.engine import make_url

    options = make_url(url).query.get("options")
    text = options if isinstance(options, str) else (options[0] if options else "")
    if text.startswith("-csearch_path="):
        return text.split("=", 1)[1].split(",")[0]
    return None


def _private_file(file: Path) -> None:
    """Create ``file`` readable by this account only (0600) before anything is written
    to it, tightening an existing one: a backup holds the patients' records and the
    password hashes. SQLite, pg_dump and the JSON writer then write into it as it is."""
    fd = os.open(file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.close(fd)
    os.chmod(file, 0o600)


def backup(url: str, file: Path, *, force_json: bool = False) -> str:
    """Write a consistent copy of the database at ``url`` to ``file`` (mode 0600); the
    kind made."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    _private_file(file)
    if u.get_backend_name() == "sqlite" and not force_json:
        src = sqlite3.connect(str(u.database))
        dst = sqlite3.connect(str(file))
        try:
            src.backup(dst)  # online: a consistent snapshot, writers wait only briefly
        finally:
            dst.close()
            src.close()
        return "sqlite"
    if u.get_backend_name() == "postgresql" and not force_json and shutil.which("pg_dump"):
        uri, env = _libpq(url)
        cmd = ["pg_dump", "--format=custom", "--no-owner", "--no-privileges",
               f"--file={file}", uri]
        schema = _search_path_schema(url)
        if schema:
            cmd.insert(1, f"--schema={schema}")
        subprocess.run(cmd, check=True, env=env)  # pg_dump runs in one snapshot
        return "pg_dump"
    _json_backup(url, file)
    return "json"


def _encode(value: Any) -> Any:
    if isinstance(value, datetime | date):
        return value.isoformat()
    if isinstance(value, bytes | memoryview):
        return base64.b64encode(bytes(value)).decode()
    return value


def _json_backup(url: str, file: Path) -> None:
    from sqlalchemy import create_engine, select, text

    from app.models import Base

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            if engine.dialect.name == "postgresql":
                conn.execute(text("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, "
                                  "READ ONLY"))
            else:
                conn.exec_driver_sql("BEGIN")  # one read transaction: one snapshot
            revision = conn.scalar(text("SELECT version_num FROM alembic_version"))
            tables = {}
            for table in Base.metadata.sorted_tables:
                rows = conn.execute(select(table).order_by(*table.primary_key.columns))
                tables[table.name] = {
                    "columns": [c.name for c in table.columns],
                    "rows": [[_encode(v) for v in row] for row in rows],
                }
            conn.rollback()
    finally:
        engine.dispose()
    file.write_text(json.dumps({"format": _JSON_FORMAT, "revision": revision,
                                "tables": tables}))


def _decode(column: Any, value: Any) -> Any:
    from sqlalchemy import Date, DateTime, LargeBinary

    if value is None:
        return None
    typ = column.type
    impl = getattr(typ, "impl", typ)
    if isinstance(impl, DateTime) or isinstance(typ, DateTime):
        return datetime.fromisoformat(value)
    if isinstance(impl, Date) or isinstance(typ, Date):
        return date.fromisoformat(value)
    if isinstance(impl, LargeBinary):
        return base64.b64decode(value)
    return value


def _require_empty(url: str) -> None:
    from sqlalchemy import create_engine, inspect

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            names = inspect(conn).get_table_names()
    finally:
        engine.dispose()
    if names:
        raise ValueError(f"the target database is not empty ({len(names)} tables); "
                         "restore into a new, empty database")


def restore(url: str, file: Path) -> None:
    """Load the backup ``file`` into the empty database at ``url``."""
    from sqlalchemy.engine import make_url

    _require_empty(url)
    head = file.open("rb").read(16)
    u = make_url(url)
    if head.startswith(_SQLITE_MAGIC):
        if u.get_backend_name() != "sqlite":
            raise ValueError("a SQLite backup restores into SQLite only (make a --format "
                             "json backup to move between databases)")
        src = sqlite3.connect(str(file))
        dst = sqlite3.connect(str(u.database))
        try:
            src.backup(dst)
        finally:
            dst.close()
            src.close()
        return
    if head.startswith(_PGDUMP_MAGIC):
        if u.get_backend_name() != "postgresql":
            raise ValueError("a pg_dump backup restores into PostgreSQL only")
        uri, env = _libpq(url)
        subprocess.run(["pg_restore", "--no-owner", "--no-privileges", "--exit-on-error",
                        "--single-transaction", f"--dbname={uri}", str(file)],
                       check=True, env=env)
        return
    try:
        dump = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError("not a HIPSTRESS backup file (neither SQLite, pg_dump nor "
                         "JSON)") from None
    _json_restore(url, dump)


def _restore_engine(url: str) -> Any:
    """An engine whose transactions include DDL on SQLite too (pysqlite would commit
    each CREATE TABLE at once), with statement parameters kept out of its errors."""
    from sqlalchemy import create_engine, event

    engine = create_engine(url, hide_parameters=True)
    if engine.dialect.name == "sqlite":
        @event.listens_for(engine, "connect")
        def _no_driver_transactions(dbapi_conn: Any, _record: Any) -> None:
            dbapi_conn.isolation_level = None

        @event.listens_for(engine, "begin")
        def _begin(conn: Any) -> None:
            conn.exec_driver_sql("BEGIN IMMEDIATE")
    return engine


def _json_restore(url: str, dump: dict[str, Any]) -> None:
    """Check every row against the target first, then create the schema and insert the
    rows in one transaction: a failure leaves the target as empty as it was."""
    from alembic import command
    from sqlalchemy import text
    from sqlalchemy.exc import DBAPIError

    from app.cli.backup_check import problems
    from app.core.db import alembic_config
    from app.core.logging import scrub
    from app.models import Base

    if not isinstance(dump, dict) or dump.get("format") != _JSON_FORMAT:
        raise ValueError("not a HIPSTRESS backup file")
    engine = _restore_engine(url)
    try:
        found = problems(dump, engine.dialect.name)
        if found:
            raise ValueError(f"{len(found)} problem(s) with the backup for this database; "
                             "nothing was written:\n  " + "\n  ".join(found))
        table = None
        try:
            with engine.begin() as conn:
                # The schema of the backup's revision; the server migrates further at
                # start-up.
                cfg = alembic_config(url)
                cfg.attributes["connection"] = conn
                command.upgrade(cfg, dump["revision"])
                for table in Base.metadata.sorted_tables:
                    data = dump["tables"].get(table.name)
                    if not data or not data["rows"]:
                        continue
                    cols = [table.c[name] for name in data["columns"]]
                    conn.execute(table.insert(), [
                        {c.name: _decode(c, v) for c, v in zip(cols, row, strict=True)}
                        for row in data["rows"]])
                table = None
                if engine.dialect.name == "postgresql":
                    _reset_sequences(conn, text)
        except DBAPIError as exc:
            # the first line of the driver's message (its DETAIL may quote values, the
            # parameters are hidden): what failed, not what was in the row
            reason = scrub(str(exc.orig).splitlines()[0] if str(exc.orig) else
                           type(exc.orig).__name__)
            where = f" in table {table.name}" if table is not None else ""
            raise ValueError(f"the restore failed{where}: {reason}; nothing was "
                             "written") from None
    finally:
        engine.dispose()


def _reset_sequences(conn: Any, text: Any) -> None:
    from app.models import Base

    for table in Base.metadata.sorted_tables:
        if "id" in table.c and table.c["id"].primary_key:
            # Inserted ids bypassed the sequence: continue after the largest.
            conn.execute(text(
                f"SELECT setval(pg_get_serial_sequence('{table.name}', 'id'), "
                f"COALESCE(MAX(id), 1), MAX(id) IS NOT NULL) FROM {table.name}"))
