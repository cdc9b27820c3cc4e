"""Login protection: lock-outs after repeated failures, and bounded password hashing.

Policy (defaults; each is a setting, :class:`app.core.config.Settings`):

- **per account**: 5 failed logins within 15 min lock the account for 15 min;
- **per address**: 20 failed logins from one client address within 1 min lock that
  address out for 5 min (whatever account it tries);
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

from sqlalchemy import delete, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import LoginThrottle, utcnow
from app.services.errors import DomainError

__all__ = ["Policy", "Locked", "HashingBusy", "hashing_slot", "check", "record_failure",
           "record_success", "clear", "active_locks", "account_key", "address_key",
           "HASH_SLOTS"]

#: Argon2 hashes computed at once per process (each takes 64 MiB for ~0.1 s).
HASH_SLOTS = 2


@dataclass(frozen=True)
class Policy:
    """Limits of the lock-out (see the module docstring)."""

    account_failures: int = 5
    account_window: timedelta = timedelta(minutes=15)
    account_lockout: timedelta = timedelta(minutes=15)
    address_failures: int = 20
    address_window: timedelta = timedelta(minutes=1)
    address_lockout: timedelta = timedelta(minutes=5)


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
            f"{'s' if minutes != 1 else ''} (until {until:%H:%M} UTC). Try again later, "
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


def _locked_until(session: Session, key: str, now: datetime) -> datetime | None:
    until = session.scalar(select(LoginThrottle.locked_until).where(LoginThrottle.key == key))
    return until if until is not None and until > now else None


def check(session: Session, username: str, address: str | None) -> None:
    """Refuse a login attempt while its account or address is locked (before any
    password is checked, so a locked account costs no hashing).

    Raises
    ------
    Locked
        With the end of the lock-out.
    """
    now = utcnow()
    akey = address_key(address)
    if akey is not None and (until := _locked_until(session, akey, now)) is not None:
        raise Locked(until, account=False)
    if (until := _locked_until(session, account_key(username), now)) is not None:
        raise Locked(until, account=True)


def _hit(session: Session, key: str, now: datetime, limit: int, window: timedelta,
         lockout: timedelta) -> datetime | None:
    """Count one failure of ``key``; the end of the lock-out when it starts now."""
    row = session.get(LoginThrottle, key, with_for_update=True)
    if row is None:
        try:
            with session.begin_nested():
                session.add(LoginThrottle(key=key, failures=0, window_start=now))
        except IntegrityError:  # another process inserted it first
            pass
        row = session.get(LoginThrottle, key, with_for_update=True, populate_existing=True)
        assert row is not None
    if row.window_start <= now - window and (row.locked_until is None
                                              or row.locked_until <= now):
        row.failures, row.window_start, row.locked_until = 0, now, None
    # Atomic increment: parallel failures of one account all count.
    session.execute(update(LoginThrottle).where(LoginThrottle.key == key)
                    .values(failures=LoginThrottle.failures + 1)
                    .execution_options(synchronize_session=False))
    session.flush()
    failures = session.scalar(select(LoginThrottle.failures).where(LoginThrottle.key == key))
    if failures is not None and failures >= limit and (row.locked_until is None
                                                       or row.locked_until <= now):
        until = now + lockout
        session.execute(update(LoginThrottle).where(LoginThrottle.key == key)
                        .values(locked_until=until)
                        .execution_options(synchronize_session=False))
        return until
    return None


def record_failure(session: Session, username: str, address: str | None,
                   policy: Policy) -> tuple[datetime | None, datetime | None]:
    """Count a failed login for the account and the address (in the caller's
    transaction); returns the ends of the lock-outs that start with this failure
    (account, address), ``None`` for each that did not."""
    now = utcnow()
    # Forget counters that can no longer matter, so unknown names do not pile up.
    horizon = now - max(policy.account_window, policy.address_window)
    session.execute(delete(LoginThrottle)
                    .where(LoginThrottle.window_start < horizon)
                    .where((LoginThrottle.locked_until.is_(None))
                           | (LoginThrottle.locked_until < now))
                    .execution_options(synchronize_session=False))
    account = _hit(session, account_key(username), now, policy.account_failures,
                   policy.account_window, policy.account_lockout)
    akey = address_key(address)
    addr = None if akey is None else _hit(session, akey, now, policy.address_failures,
                                          policy.address_window, policy.address_lockout)
    return account, addr


def record_success(session: Session, username: str) -> None:
    """Forget the account's failures after a successful login."""
    session.execute(delete(LoginThrottle).where(LoginThrottle.key == account_key(username))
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
