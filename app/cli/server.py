"""``hipstress serve``, ``hipstress users ...`` and ``hipstress api-keys ...``.

``serve`` migrates the database, creates the first administrator when there is no account
(a one-time password written to ``HIPSTRESS_DATA_DIR/admin-password``, mode 0600, unless
``HIPSTRESS_ADMIN_PASSWORD`` is set: the log says where, never the password) and runs
uvicorn on 127.0.0.1:8000.
"""

from __future__ import annotations

import argparse
import getpass
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "PASSWORD_FILE"]

#: The file in the data directory holding the first administrator's one-time password.
PASSWORD_FILE = "admin-password"


def register(sub: Any) -> None:
    """Add the ``serve``, ``users`` and ``api-keys`` sub-commands."""
    s = sub.add_parser("serve", help="run the web application and the REST API")
    s.add_argument("--host", default="127.0.0.1", help="interface to bind (127.0.0.1)")
    s.add_argument("--port", type=int, default=8000, help="TCP port (8000)")
    s.add_argument("--workers", type=int, default=1, help="uvicorn worker processes (1)")
    s.set_defaults(handler=_serve)

    u = sub.add_parser("users", help="manage accounts")
    usub = u.add_subparsers(dest="users_command", required=True, metavar="ACTION")
    a = usub.add_parser("add", help="create an account and print its password")
    a.add_argument("username")
    a.add_argument("--role", choices=["admin", "clinician", "researcher"], default="clinician")
    a.add_argument("--password-stdin", action="store_true",
                   help="read the password from standard input instead of generating one")
    a.set_defaults(handler=_users_add)
    r = usub.add_parser("reset", help="set a new password (printed once)")
    r.add_argument("username")
    r.add_argument("--password-stdin", action="store_true")
    r.set_defaults(handler=_users_reset)
    for action, text in (("deactivate", "stop an account from logging in (ends its sessions)"),
                         ("reactivate", "allow a deactivated account to log in again")):
        d = usub.add_parser(action, help=text)
        d.add_argument("username")
        d.set_defaults(handler=_users_set_active, active=action == "reactivate")
    ls = usub.add_parser("list", help="list accounts")
    ls.set_defaults(handler=_users_list)

    k = sub.add_parser("api-keys", help="manage API keys for hospital systems")
    ksub = k.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    c = ksub.add_parser("create", help="create a key and print it once")
    c.add_argument("--name", required=True, help="name of the system using the key")
    c.add_argument("--role", choices=["admin", "clinician", "researcher"], default="clinician")
    c.set_defaults(handler=_keys_create)
    rv = ksub.add_parser("revoke", help="revoke a key")
    rv.add_argument("--name", required=True)
    rv.set_defaults(handler=_keys_revoke)
    kl = ksub.add_parser("list", help="list keys (never the keys themselves)")
    kl.set_defaults(handler=_keys_list)


def _database() -> Any:
    from app.core.config import get_settings
    from app.core.db import Database

    db = Database(get_settings().database_url)
    db.migrate()
    return db


def _password(args: argparse.Namespace) -> str | None:
    if not args.password_stdin:
        return None
    if sys.stdin.isatty():
        return getpass.getpass("password: ")
    return sys.stdin.readline().rstrip("\n")


def _fail(exc: Exception) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2


def _serve(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError
    from sqlalchemy.exc import IntegrityError

    from app.core.config import get_settings
    from app.core.logging import configure_logging
    from app.services.errors import InvalidInput
    from app.services.users import ensure_admin, list_users

    try:
        settings = get_settings()
    except ValidationError as exc:  # e.g. HIPSTRESS_TIMEZONE=Mars/Olympus
        return _fail(ValueError("; ".join(str(e["msg"]).removeprefix("Value error, ")
                                          for e in exc.errors())))
    reason = _unwritable(settings.data_dir)
    if reason:
        return _fail(ValueError(reason))
    try:
        settings.resolved_secret_key()
    except ValueError as exc:  # production without a proper HIPSTRESS_SECRET_KEY
        return _fail(exc)
    configure_logging(settings.log_level, json_lines=settings.log_json)
    _writable_cache_home(settings.data_dir)
    db = _database()
    try:
        for attempt in (1, 2):
            try:
                with db.session() as session:
                    users = [u for u in list_users(session) if not u.is_service]
                    first_start = not users
                    pw = ensure_admin(session, settings.admin_password)
                    pending = first_start or any(
                        u.username == "admin" and u.must_change_password for u in users)
                break
            except IntegrityError:
                # another instance, starting at the same moment on the same empty
                # database, created the administrator first: this one found no account
                # and lost the insert; looking again finds it
                if attempt == 2:
                    raise
    except InvalidInput as exc:  # HIPSTRESS_ADMIN_PASSWORD breaks the password policy
        return _fail(ValueError(f"HIPSTRESS_ADMIN_PASSWORD: {exc}"))
    finally:
        db.dispose()
    path = (settings.data_dir / PASSWORD_FILE).absolute()
    if pw is not None:
        _write_private(path, pw + "\n")
    elif not pending:
        path.unlink(missing_ok=True)  # replaced at the first login: no longer of use
    print(_login_banner(args.host, args.port, path if path.exists() else None, first_start),
          flush=True)
    # The client address (per-address login limit, logs) comes from X-Forwarded-For only
    # when the connection comes from a proxy named in HIPSTRESS_FORWARDED_ALLOW_IPS.
    proxies = settings.forwarded_allow_ips
    uvicorn.run("app.main:app", host=args.host, port=args.port, workers=args.workers,
                access_log=False, log_config=None, proxy_headers=proxies is not None,
                forwarded_allow_ips=proxies)
    return 0


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` readable by this account only (0600 from the start:
    written to a private temporary file, then renamed over any older one)."""
    from app.core.db import private_dir

    private_dir(path.parent)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _writable_cache_home(data_dir: Path) -> None:
    """Give Fontconfig (WeasyPrint's fonts) and matplotlib writable cache and config
    folders when the home directory is not writable (a container under an arbitrary
    UID): ``XDG_CACHE_HOME`` and ``XDG_CONFIG_HOME`` default to ``data_dir/cache`` and
    ``data_dir/config`` then; otherwise every start logs cache errors and rescans the
    fonts. Variables already set are kept."""
    home = Path(os.path.expanduser("~"))
    for var, sub, name in (("XDG_CACHE_HOME", ".cache", "cache"),
                           ("XDG_CONFIG_HOME", ".config", "config")):
        if os.environ.get(var):
            continue
        default = home / sub
        if os.access(default if default.exists() else home, os.W_OK):
            continue
        from app.core.db import private_dir

        target = (data_dir / name).absolute()
        private_dir(target)
        os.environ[var] = str(target)  # inherited by the PDF worker processes


def _unwritable(data_dir: Path) -> str | None:
    """Why ``data_dir`` cannot hold the database and keys, or None when it can."""
    probe = data_dir
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if os.access(probe, os.W_OK | os.X_OK):
        return None
    st = probe.stat()
    return (f"the data directory {data_dir.absolute()} is not writable: {probe} belongs to "
            f"uid {st.st_uid} gid {st.st_gid} (mode {st.st_mode & 0o7777:o}) and this "
            f"process runs as uid {os.getuid()} gid {os.getgid()}; give it to this user "
            "or to its group (e.g. chgrp 0 and chmod g+rwx, the OpenShift convention), "
            "or set HIPSTRESS_DATA_DIR")


def _login_banner(host: str, port: int, password_file: Path | None, first_start: bool) -> str:
    """The first thing ``serve`` prints: where to open the application, as whom to log
    in and where that account's password is (the file's path, never the password)."""
    shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
    url = f"http://{shown}:{port}/"
    head = f"HIPSTRESS serving on {url} - open it in a browser and log in"
    if password_file is not None:
        return (f"{head} as user 'admin' with the one-time password in {password_file} "
                "(readable by this account only). You will be asked to replace it at the "
                "first login, and the file is deleted at the next start after that "
                "(lost it? hipstress users reset admin).")
    if first_start:
        return (f"{head} as user 'admin' with the password set in "
                "HIPSTRESS_ADMIN_PASSWORD.")
    return (f"{head} with your account. The administrator 'admin' was given a one-time "
            "password at the first start; lost it? hipstress users reset admin "
            "(prints a new one).")


def _call(fn: Any, **kwargs: Any) -> tuple[Any, int]:
    """Run a service function in a session: ``(result, 0)``, or ``(None, 2)`` after
    printing the domain error (duplicate name, unknown user, short password ...)."""
    from app.services.errors import DomainError

    with _database().session() as session:
        try:
            return fn(session, **kwargs), 0
        except DomainError as exc:
            return None, _fail(exc)


def _users_add(args: argparse.Namespace) -> int:
    from app.services.users import create_user

    made, code = _call(create_user, username=args.username, role=args.role,
                       password=_password(args))
    if code:
        return code
    user, pw = made
    print(f"created {user.role} {user.username!r}")
    if not args.password_stdin:
        print(f"password: {pw}")
        print("(a one-time password: it must be changed at the first login)", file=sys.stderr)
    return 0


def _users_reset(args: argparse.Namespace) -> int:
    from app.services.users import reset_password

    pw, code = _call(reset_password, username=args.username, password=_password(args))
    if code:
        return code
    if args.username == "admin":  # the first start's password file no longer holds it
        from app.core.config import get_settings

        (get_settings().data_dir / PASSWORD_FILE).unlink(missing_ok=True)
    print(f"password of {args.username!r} reset")
    if not args.password_stdin:
        print(f"password: {pw}")
    print("(a one-time password: it must be changed at the first login)", file=sys.stderr)
    return 0


def _users_set_active(args: argparse.Namespace) -> int:
    from app.services.users import deactivate_user, get_user, reactivate_user

    def change(session: Any, *, username: str) -> Any:
        fn = reactivate_user if args.active else deactivate_user
        return fn(session, user_id=get_user(session, username).id, actor=None,
                  channel="cli")

    _, code = _call(change, username=args.username)
    if code:
        return code
    print(f"{args.username!r} {'reactivated' if args.active else 'deactivated'}")
    return 0


def _users_list(args: argparse.Namespace) -> int:
    from app.services.users import list_users

    with _database().session() as session:
        for u in list_users(session):
            kind = "service" if u.is_service else "person"
            state = "active" if u.is_active else "disabled"
            if u.must_change_password:
                state += ", one-time password"
            print(f"{u.username}\t{u.role}\t{kind}\t{state}")
    return 0


def _keys_create(args: argparse.Namespace) -> int:
    from app.services.users import create_api_key

    k, code = _call(create_api_key, name=args.name, role=args.role)
    if code:
        return code
    print(f"API key {k.name!r} ({k.role}); it is shown only once:", file=sys.stderr)
    print(k.key)
    return 0


def _keys_revoke(args: argparse.Namespace) -> int:
    from app.services.users import revoke_api_key

    _, code = _call(revoke_api_key, name=args.name)
    if code:
        return code
    print(f"API key {args.name!r} revoked")
    return 0


def _keys_list(args: argparse.Namespace) -> int:
    from app.core.clock import fmt_time
    from app.services.users import list_api_keys

    with _database().session() as session:
        for k in list_api_keys(session):
            state = f"revoked {k.revoked_at:%Y-%m-%d}" if k.revoked_at else "active"
            used = fmt_time(k.last_used_at) if k.last_used_at else "never used"
            print(f"{k.name}\t{k.prefix}…\t{k.user.role}\t{state}\t{used}")
    return 0
