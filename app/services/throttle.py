"""Login protection: lock-outs after repeated failures, and bounded password hashing.

Policy (defaults; each is a setting, :class:`app.core.config.Settings`):

- **per account**: 5 failed logins within 15 min lock the account for 15 min;
- **per address**: 20 failed logins from one client address within 1 min lock that
  address out for 5 min (whatever account it tries);
- every attempt is counted *before* its password is checked, in one conditional
  ``UPDATE`` that also enforces the limit (:func:`reserve`), so at most the configured
  number of passwords is ever verified per window, however many requests arrive at once
  (a successful login takes its attempt back and clears the account's count);
- while locked, even the right password is refused, with a message saying until when;
  a successful login clears the account's count; an administrator can clear a lock
  (``Administration → Users``, :func:`clear`).

The counters live in the database table ``login_throttle`` so that every server process
(and a restart) sees the same state. Unknown user names are counted like real ones, so
the answer does not reveal which accounts exist.

Password hashing (Argon2id, 64 MiB per hash) is limited to :data:`HASH_SLOTS` at once per
process with :func:`hashing_slot`: parallel logins wait in a queue instead of each taking
64 MiB, and a login that waits longer than the queue timeout is answered
"busy, retry" (:class:`HashingBusy`: HTTP 503 with ``Retry-After``).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import case, delete, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.core.clock import fmt_time
from app.core.config import LoginPolicy as Policy
from app.models import LoginThrottle, utcnow
from app.services.errors import DomainError

__all__ = ["Policy", "Locked", "HashingBusy", "hashing_slot", "check", "reserve", "Attempt",
           "cancel",
           "record_failure",
           "record_success", "clear", "active_locks", "account_key", "address_key",
           "HASH_SLOTS"]

#: Argon2 hashes computed at once per process (each takes 64 MiB for ~0.1 s).
HASH_SLOTS = 2


class Locked(DomainError):
    """Too many failed logins: the account or the address is locked until ``until``."""

    status_code = 429

    def __init__(self, until: datetime, *, account: bool) -> None:
        self.until = until
        self.retry_after = max(1, math.ceil((until - utcnow()).total_seconds()))
        minutes = max(1, math.ceil(self.retry_after / 60))
        who = "this account is" if account else "logins from your address are"
        super().__init__(
            f"Too many failed logins: {who} locked for {minutes} more minute"
            f"{'s' if minutes != 1 else ''} (until {fmt_time(until, time_only=True)}). "
            "Try again later, "
            "or ask an administrator to unlock the account.")


class HashingBusy(DomainError):
    """Every password-hashing slot stayed taken for the whole queue timeout."""

    status_code = 503
    retry_after = 5

    def __init__(self) -> None:
        super().__init__("The server is busy checking other logins; try again in a few "
                         "seconds.")


_slots = threading.BoundedSemaphore(HASH_SLOTS)


@contextmanager
def hashing_slot(timeout: float = 30.0) -> Iterator[None]:
    """Hold one of the :data:`HASH_SLOTS` while hashing or verifying a password.

    Raises
    ------
    HashingBusy
        When no slot frees within ``timeout`` seconds.
    """
    if not _slots.acquire(timeout=timeout):
        raise HashingBusy()
    try:
        yield
    finally:
        _slots.release()


def account_key(username: str) -> str:
    """Throttle key of a user name (case-folded, so ``Admin`` and ``admin`` count as one)."""
    return "user:" + username.strip().casefold()[:100]


def address_key(address: str | None) -> str | None:
    """Throttle key of a client address (``None`` when it is unknown)."""
    return "addr:" + address[:100] if address else None


def _ensure_row(session: Session, key: str, now: datetime) -> None:
    if session.scalar(select(LoginThrottle.key).where(LoginThrottle.key == key)) is None:
        try:
            with session.begin_nested():
                session.add(LoginThrottle(key=key, failures=0, window_start=now))
        except IntegrityError:  # another process inserted it first
            pass


def _take(session: Session, key: str, now: datetime, limit: int, window: timedelta,
          lockout: timedelta) -> int | datetime:
    """Reserve one attempt of ``key``: its number in the window, or the end of the
    lock-out that refuses it.

    One conditional ``UPDATE`` both checks the limit and counts the attempt, so parallel
    requests (threads, processes, instances) cannot all pass the check before any of
    them is counted: the database serialises the updates of one row (PostgreSQL
    re-evaluates the ``WHERE`` of a waiting update on the row it finally locks; SQLite
    has one writer at a time).
    """
    _ensure_row(session, key, now)
    row = LoginThrottle
    # A finished lock-out or a window gone by starts afresh.
    session.execute(update(row).where(row.key == key).where(
        ((row.locked_until.is_not(None)) & (row.locked_until <= now))
        | (row.locked_until.is_(None) & (row.window_start <= now - window)))
        .values(failures=0, window_start=now, locked_until=None)
        .execution_options(synchronize_session=False))
    taken = session.execute(
        update(row).where(row.key == key).where(row.failures < limit)
        .where(row.locked_until.is_(None) | (row.locked_until <= now))
        .values(failures=row.failures + 1,
                # the attempt that reaches the limit locks at once: no later one is
                # verified, whatever the outcome of those still being verified
                locked_until=case((row.failures + 1 >= limit, now + lockout),
                                  else_=row.locked_until))
        .execution_options(synchronize_session=False))
    if getattr(taken, "rowcount", 0) == 1:
        number = session.scalar(select(row.failures).where(row.key == key))
        return int(number or limit)
    until = session.scalar(select(row.locked_until).where(row.key == key))
    return until if until is not None and until > now else now + lockout


def _give_back(session: Session, key: str) -> None:
    """Return a reserved attempt (its request was refused before the password check)."""
    session.execute(update(LoginThrottle).where(LoginThrottle.key == key)
                    .where(LoginThrottle.failures > 0)
                    .values(failures=LoginThrottle.failures - 1)
                    .execution_options(synchronize_session=False))


@dataclass(frozen=True)
class Attempt:
    """A login attempt allowed to check its password (:func:`reserve`): its number in
    the account's and in the address's window."""

    account: int
    address: int | None


def reserve(session: Session, username: str, address: str | None,
            policy: Policy) -> Attempt:
    """Count a login attempt *before* its password is checked, and commit.

    Every attempt counts as a failure until :func:`record_success` takes it back, so at
    most ``policy.account_failures`` passwords are ever verified per account and window
    (and ``address_failures`` per address), however many requests arrive at once. An
    attempt whose process dies before the verdict stays counted (the safe side).

    Raises
    ------
    Locked
        The account or the address is locked (nothing is counted).
    """
    now = utcnow()
    # Forget counters that can no longer matter, so unknown names do not pile up.
    horizon = now - max(policy.account_window, policy.address_window)
    session.execute(delete(LoginThrottle)
                    .where(LoginThrottle.window_start < horizon)
                    .where((LoginThrottle.locked_until.is_(None))
                           | (LoginThrottle.locked_until < now))
                    .execution_options(synchronize_session=False))
    akey = address_key(address)
    addr: int | None = None
    if akey is not None:
        got = _take(session, akey, now, policy.address_failures, policy.address_window,
                    policy.address_lockout)
        if isinstance(got, datetime):
            session.commit()
            raise Locked(got, account=False)
        addr = got
    got = _take(session, account_key(username), now, policy.account_failures,
                policy.account_window, policy.account_lockout)
    if isinstance(got, datetime):
        if akey is not None:
            _give_back(session, akey)
        session.commit()
        raise Locked(got, account=True)
    session.commit()
    return Attempt(account=got, address=addr)


def check(session: Session, username: str, address: str | None) -> None:
    """Refuse while the account or the address is locked (a read only; a login uses
    :func:`reserve`, which checks and counts in one step).

    Raises
    ------
    Locked
        With the end of the lock-out.
    """
    now = utcnow()
    for key, account in ((address_key(address), False), (account_key(username), True)):
        if key is None:
            continue
        until = session.scalar(select(LoginThrottle.locked_until)
                               .where(LoginThrottle.key == key))
        if until is not None and until > now:
            raise Locked(until, account=account)


def cancel(session: Session, attempt: Attempt, username: str, address: str | None,
           policy: Policy) -> None:
    """Give back an attempt whose password was never checked (the server was busy),
    lifting the lock-out it started."""
    keys = [(account_key(username), attempt.account >= policy.account_failures)]
    if (akey := address_key(address)) is not None and attempt.address is not None:
        keys.append((akey, attempt.address >= policy.address_failures))
    for key, locked_by_it in keys:
        _give_back(session, key)
        if locked_by_it:
            session.execute(update(LoginThrottle).where(LoginThrottle.key == key)
                            .values(locked_until=None)
                            .execution_options(synchronize_session=False))


def record_failure(attempt: Attempt, policy: Policy) -> tuple[bool, bool]:
    """Whether this failed attempt started the lock-out of the account and of the
    address (it was already counted by :func:`reserve`)."""
    return (attempt.account >= policy.account_failures,
            attempt.address is not None and attempt.address >= policy.address_failures)


def record_success(session: Session, username: str, address: str | None = None,
                   attempt: Attempt | None = None, policy: Policy | None = None) -> None:
    """Forget the account's failures after a successful login, and give the address
    back the attempt :func:`reserve` counted (only failures count there), lifting the
    address's lock-out if this very attempt started it."""
    session.execute(delete(LoginThrottle).where(LoginThrottle.key == account_key(username))
                    .execution_options(synchronize_session=False))
    akey = address_key(address)
    if akey is None:
        return
    _give_back(session, akey)
    if (attempt is not None and policy is not None and attempt.address is not None
            and attempt.address >= policy.address_failures):
        session.execute(update(LoginThrottle).where(LoginThrottle.key == akey)
                        .values(locked_until=None)
                        .execution_options(synchronize_session=False))


def clear(session: Session, username: str) -> bool:
    """Lift the lock-out of an account (administrators); whether there was one."""
    result = session.execute(delete(LoginThrottle)
                             .where(LoginThrottle.key == account_key(username))
                             .execution_options(synchronize_session=False))
    return bool(getattr(result, "rowcount", 0))


def active_locks(session: Session) -> dict[str, datetime]:
    """Locked accounts (case-folded user name → end of the lock-out)."""
    now = utcnow()
    rows = session.execute(select(LoginThrottle.key, LoginThrottle.locked_until)
                           .where(LoginThrottle.key.startswith("user:"))
                           .where(LoginThrottle.locked_until > now))
    return {k[5:]: until for k, until in rows if until is not None}
