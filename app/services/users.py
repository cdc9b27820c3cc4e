"""Accounts and API keys: creation, authentication, reset, revocation."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from app.core.security import (
    api_key_prefix,
    hash_api_key,
    hash_password,
    new_api_key,
    new_password,
    verify_password,
)
from app.models import ROLES, ApiKey, User, username_key, utcnow
from app.schemas.text import bidi_problem, text_problem
from app.services import audit, throttle
from app.services.errors import Conflict, Forbidden, InvalidInput, NotFound
from app.services.passwords import check_password

__all__ = [
    "create_user",
    "authenticate",
    "unlock_user",
    "locked_users",
    "change_password",
    "reset_password",
    "list_users",
    "get_user",
    "get_person",
    "deactivate_user",
    "reactivate_user",
    "ensure_admin",
    "create_api_key",
    "revoke_api_key",
    "list_api_keys",
    "get_api_key",
    "user_for_api_key",
    "NewApiKey",
    "LAST_USED_RESOLUTION",
]

#: ``ApiKey.last_used_at`` is written at most this often per key, so that a busy hospital
#: system does not turn every API request into a database write.
LAST_USED_RESOLUTION = timedelta(minutes=1)

_DUMMY_HASH = hash_password("timing-equaliser")


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise InvalidInput(f"role must be one of {', '.join(ROLES)}; {role!r} was given",
                           field="role")


#: Prefix of the service account of an API key (``api:<key name>``): reserved, so that
#: no person account can become (or be mistaken for) a key's account.
SERVICE_PREFIX = "api:"
#: Longest user name [characters] (the column's width).
MAX_USERNAME = 64
#: Longest API key name [characters]: its service account's name must fit the column.
MAX_KEY_NAME = MAX_USERNAME - len(SERVICE_PREFIX)


def _check_username(username: str, field: str = "username",
                    limit: int = MAX_USERNAME) -> str:
    u = username.strip()
    if not (1 <= len(u) <= limit) or any(c.isspace() for c in u):
        raise InvalidInput(f"{field} must be 1 to {limit} characters without spaces",
                           field=field)
    if any(c < " " or c == "\x7f" for c in u):
        raise InvalidInput(f"{field} must not contain control characters", field=field)
    try:
        u.encode("utf-8")
    except UnicodeEncodeError:
        raise InvalidInput(f"{field} must not contain unpaired surrogates (invalid "
                           "Unicode)", field=field) from None
    if (problem := bidi_problem(u)) is not None:
        # U+202E and the like reorder what follows them: "admin\u202enimda" would show
        # as another name in the user list and the audit trail.
        raise InvalidInput(f"{field} {problem}", field=field)
    return u


def _check_person_name(username: str) -> str:
    u = _check_username(username)
    if u.casefold().startswith(SERVICE_PREFIX):
        raise InvalidInput(f"username must not begin with {SERVICE_PREFIX!r} (reserved for "
                           "the accounts of API keys)", field="username")
    return u


def create_user(session: Session, *, username: str, role: str, password: str | None = None,
                actor: User | None = None, channel: str = "cli",
                must_change_password: bool = False) -> tuple[User, str]:
    """Create an account; returns it with its password (a generated one if not given).

    A generated password is a one-time password: the user must choose their own at the
    first login. A given password must pass :func:`app.services.passwords.check_password`.

    Raises
    ------
    Conflict
        When the username is taken.
    InvalidInput
        A bad username or role, or a password breaking the policy.
    """
    username = _check_person_name(username)
    _check_role(role)
    if session.scalar(select(User).where(User.username_key == username_key(username))
                      ) is not None:
        raise Conflict(f"user {username!r} already exists (user names are unique "
                       "regardless of case)")
    if password is not None:
        check_password(password, username)
    pw = password or new_password()
    with throttle.hashing_slot():
        pw_hash = hash_password(pw)
    user = User(username=username, role=role, password_hash=pw_hash,
                must_change_password=must_change_password or password is None)
    session.add(user)
    session.flush()
    audit.record(session, user=actor, action="user.create", entity="user", entity_id=user.id,
                 channel=channel)
    session.commit()
    return user, pw


def get_user(session: Session, username: str) -> User:
    """The account named ``username`` (raises :class:`NotFound`)."""
    user = session.scalar(select(User).where(User.username_key == username_key(username)))
    if user is None:
        raise NotFound(f"no user {username!r}")
    return user


def get_person(session: Session, user_id: int) -> User:
    """The (non-service) account with this id (raises :class:`NotFound`).

    Service accounts belong to API keys and are managed through those.
    """
    user = session.get(User, user_id)
    if user is None or user.is_service:
        raise NotFound(f"no user #{user_id}")
    return user


def list_users(session: Session, *, people_only: bool = False) -> list[User]:
    """Every account by username; without service accounts with ``people_only``."""
    stmt = select(User).order_by(User.username)
    if people_only:
        stmt = stmt.where(~User.is_service)
    return list(session.scalars(stmt))


def reset_password(session: Session, *, username: str, password: str | None = None,
                   actor: User | None = None, channel: str = "cli") -> str:
    """Give ``username`` a new password (generated if not given) and return it.

    Either way the administrator knows the new password, so it is a one-time password
    the user must replace at the next login. The account is also reactivated (the CLI's
    way of unlocking an account; a deactivated account stays deactivated on the web,
    which refuses to reset it).
    """
    user = get_user(session, username)
    if user.is_service:
        raise InvalidInput(f"{username!r} is the account of an API key; it has no password",
                           field="username")
    if password is not None:
        check_password(password, user.username)
    pw = password or new_password()
    with throttle.hashing_slot():
        user.password_hash = hash_password(pw)
    user.must_change_password = True
    if not user.is_active:
        user.is_active = True
        audit.record(session, user=actor, action="user.reactivate", entity="user",
                     entity_id=user.id, channel=channel)
    user.session_epoch += 1  # sessions opened with the old password end
    audit.record(session, user=actor, action="user.reset_password", entity="user",
                 entity_id=user.id, channel=channel)
    session.commit()
    return pw


def change_password(session: Session, user: User, *, current: str, new: str,
                    channel: str = "web") -> None:
    """Replace the user's password after checking the current one.

    Raises
    ------
    InvalidInput
        Wrong current password, a new one breaking the policy
        (:func:`app.services.passwords.check_password`) or equal to the old.
    """
    with throttle.hashing_slot():
        right = verify_password(user.password_hash, current)
    if not right:
        raise InvalidInput("the current password is wrong", field="current_password")
    check_password(new, user.username, field="new_password")
    if new == current:
        raise InvalidInput("the new password must differ from the current one",
                           field="new_password")
    with throttle.hashing_slot():
        user.password_hash = hash_password(new)
    user.must_change_password = False
    user.session_epoch += 1  # other sessions opened with the old password end
    audit.record(session, user=user, action="user.change_password", entity="user",
                 entity_id=user.id, channel=channel)
    session.commit()


def _set_active(session: Session, user_id: int, active: bool, actor: User | None,
                channel: str) -> User:
    user = get_person(session, user_id)
    if not active and actor is not None and user.id == actor.id:
        raise Forbidden("you cannot deactivate your own account")
    if user.is_active != active:
        user.is_active = active
        # Deactivation ends every session at once; bumping the epoch also keeps a cookie
        # from before the deactivation dead after a reactivation.
        user.session_epoch += 1
        audit.record(session, user=actor, action="user.reactivate" if active
                     else "user.deactivate", entity="user", entity_id=user.id,
                     channel=channel)
        session.commit()
    return user


def deactivate_user(session: Session, *, user_id: int, actor: User | None,
                    channel: str = "web") -> User:
    """Deactivate an account: it can no longer log in and its sessions end.

    Raises
    ------
    Forbidden
        When ``actor`` is deactivating themself (which could leave no administrator).
    NotFound
        No such person (service accounts are managed through their API keys).
    """
    return _set_active(session, user_id, False, actor, channel)


def reactivate_user(session: Session, *, user_id: int, actor: User | None,
                    channel: str = "web") -> User:
    """Allow a deactivated account to log in again (with its existing password)."""
    return _set_active(session, user_id, True, actor, channel)


def _lookup_name(username: str) -> str | None:
    """``username`` stripped, or ``None`` when it cannot be a user name (too long, a
    NUL byte, a lone surrogate or another control character: PostgreSQL would refuse the
    query, and the throttle's counter could not be stored)."""
    name = username.strip()
    if not name or len(name) > 64 or text_problem(name) is not None:
        return None
    return name


def authenticate(session: Session, username: str, password: str, *,
                 address: str | None = None, policy: throttle.Policy | None = None,
                 hash_timeout: float = 30.0) -> User | None:
    """The active, non-service user with these credentials, else ``None``.

    Records ``user.login`` or ``user.login_failed`` in the audit trail; a failure that
    reaches a limit of the lock-out policy (:mod:`app.services.throttle`) also records
    ``user.lockout`` (account) or ``user.address_lockout``, and an attempt refused
    because of a lock-out ``user.login_locked``.

    Parameters
    ----------
    address : str or None
        The client's address, for the per-address limit.
    policy : Policy or None
        Limits of the lock-out (the defaults when ``None``).
    hash_timeout : float
        Longest wait for a password-hashing slot [s].

    Raises
    ------
    Locked
        The account or address is locked: even the right password is refused.
    HashingBusy
        No hashing slot within ``hash_timeout`` (the server is flooded with logins).
    """
    policy = policy or throttle.Policy()
    name = _lookup_name(username)
    key_name = name if name is not None else "\ufffd"  # every unusable name counts as one
    try:
        attempt = throttle.reserve(session, key_name, address, policy)
    except throttle.Locked:
        audit.record(session, user=None, action="user.login_locked", actor="anonymous")
        session.commit()
        raise
    user = None if name is None else session.scalar(
        select(User).where(User.username_key == username_key(name)))
    known = user is not None and not user.is_service and user.is_active
    try:
        with throttle.hashing_slot(hash_timeout):
            # Unknown names take the same time as a real check.
            ok = verify_password(user.password_hash if known and user is not None
                                 else _DUMMY_HASH, password) and known
    except throttle.HashingBusy:
        throttle.cancel(session, attempt, key_name, address, policy)
        session.commit()
        raise
    if not ok or user is None:
        if known and user is not None:
            audit.record(session, user=user, action="user.login_failed", entity="user",
                         entity_id=user.id)
        else:
            audit.record(session, user=None, action="user.login_failed", actor="anonymous")
        account_locked, address_locked = throttle.record_failure(attempt, policy)
        if account_locked:
            audit.record(session, user=user if known else None, action="user.lockout",
                         entity="user" if known and user else None,
                         entity_id=user.id if known and user else None,
                         actor=None if known else "anonymous")
        if address_locked:
            audit.record(session, user=None, action="user.address_lockout",
                         actor="anonymous")
        session.commit()
        return None
    user.last_login_at = utcnow()
    throttle.record_success(session, key_name, address, attempt, policy)
    audit.record(session, user=user, action="user.login", entity="user", entity_id=user.id)
    session.commit()
    return user


def unlock_user(session: Session, *, user_id: int, actor: User | None,
                channel: str = "web") -> bool:
    """Lift the lock-out of an account after failed logins; whether it was locked."""
    user = get_person(session, user_id)
    cleared = throttle.clear(session, user.username)
    if cleared:
        audit.record(session, user=actor, action="user.unlock", entity="user",
                     entity_id=user.id, channel=channel)
    session.commit()
    return cleared


def locked_users(session: Session) -> dict[str, datetime]:
    """Accounts locked after failed logins: user name (case-folded) → end of the lock."""
    return throttle.active_locks(session)


def ensure_admin(session: Session, password: str | None) -> str | None:
    """On a database without any account, create the administrator ``admin``.

    Returns the one-time password when one was generated (``password`` is None), so the
    caller can print it once; ``None`` when users already exist or the password was given.
    """
    if session.scalar(select(func.count()).select_from(User).where(~User.is_service)):
        return None
    _, pw = create_user(session, username="admin", role="admin", password=password,
                        channel="cli", must_change_password=password is None)
    return None if password else pw


@dataclass(frozen=True)
class NewApiKey:
    """A freshly created key; ``key`` is shown once and never stored."""

    id: int
    name: str
    key: str
    role: str


def create_api_key(session: Session, *, name: str, role: str = "clinician",
                   actor: User | None = None, channel: str = "cli") -> NewApiKey:
    """Create an API key acting as a new service account ``api:<name>`` with ``role``."""
    name = _check_username(name, "name", limit=MAX_KEY_NAME)
    _check_role(role)
    if session.scalar(select(ApiKey).where(ApiKey.name == name)) is not None:
        raise Conflict(f"API key {name!r} already exists")
    service_name = f"{SERVICE_PREFIX}{name}"
    user = session.scalar(select(User).where(User.username_key == username_key(service_name)))
    if user is not None and not user.is_service:
        # a person account of that name (made before the prefix was reserved) is never
        # taken over as the key's account
        raise Conflict(f"the account {service_name!r} is a person's account; choose "
                       "another key name")
    if user is None:
        user = User(username=service_name, role=role, is_service=True)
        session.add(user)
    else:
        user.role = role
        user.is_active = True
    key = new_api_key()
    row = ApiKey(name=name, prefix=api_key_prefix(key), key_hash=hash_api_key(key), user=user,
                 created_by=actor.id if actor else None)
    session.add(row)
    session.flush()
    audit.record(session, user=actor, action="api_key.create", entity="api_key",
                 entity_id=row.id, channel=channel)
    session.commit()
    return NewApiKey(id=row.id, name=name, key=key, role=role)


def revoke_api_key(session: Session, *, name: str, actor: User | None = None,
                   channel: str = "cli") -> None:
    """Revoke the key ``name`` (its service account is deactivated)."""
    row = session.scalar(select(ApiKey).where(ApiKey.name == name))
    if row is None:
        raise NotFound(f"no API key {name!r}")
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        row.user.is_active = False
        audit.record(session, user=actor, action="api_key.revoke", entity="api_key",
                     entity_id=row.id, channel=channel)
        session.commit()


def get_api_key(session: Session, key_id: int) -> ApiKey:
    """The API key row with this id (raises :class:`NotFound`)."""
    row = session.get(ApiKey, key_id)
    if row is None:
        raise NotFound(f"no API key #{key_id}")
    return row


def list_api_keys(session: Session) -> list[ApiKey]:
    """Every key (revoked ones too), by name."""
    return list(session.scalars(select(ApiKey).order_by(ApiKey.name)))


def user_for_api_key(session: Session, key: str) -> User | None:
    """The active service user of a valid, unrevoked key, else ``None``.

    Records when the key was last used, to :data:`LAST_USED_RESOLUTION`: most requests
    only read, and the guarded UPDATE keeps concurrent requests from writing twice.
    """
    if not key:
        return None
    row = session.scalar(select(ApiKey).where(ApiKey.key_hash == hash_api_key(key)))
    if row is None or row.revoked_at is not None or not row.user.is_active:
        return None
    now = utcnow()
    cutoff = now - LAST_USED_RESOLUTION
    if row.last_used_at is None or row.last_used_at <= cutoff:
        session.execute(
            update(ApiKey)
            .where(ApiKey.id == row.id)
            .where((ApiKey.last_used_at.is_(None)) | (ApiKey.last_used_at <= cutoff))
            .values(last_used_at=now)
            .execution_options(synchronize_session=False))
        session.commit()
        # The row object was not part of the UPDATE; show it the value without a reload.
        set_committed_value(row, "last_used_at", now)
    return row.user
