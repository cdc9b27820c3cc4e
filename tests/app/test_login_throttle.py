"""Login protection (issue 12 part 3): lock-out per account and per address with a
clear message, audited; the right password is refused while locked; other accounts are
unaffected; 40 parallel logins keep the server's memory bounded (at most two Argon2
hashes, 64 MiB each, at once) and a correct login still succeeds."""

from __future__ import annotations

import re
import secrets
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app.core.db import Database
from app.services import audit, throttle, users
from tests.conftest import (
    ADMIN_PASSWORD,
    PASSWORD,
    LiveServer,
    csrf_from,
    make_database_url,
    running_server,
)

GOOD = "orchid-lantern-9"


@pytest.fixture(scope="module")
def server(backend: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server of its own (lock-outs must not disturb the shared one), with the
    default per-address limit (20 a minute) raised except where a test lowers it."""
    tmp = tmp_path_factory.mktemp(f"throttle-{backend}")
    url, schema = make_database_url(backend, tmp)
    srv = LiveServer(database_url=url, data_dir=tmp)
    try:
        srv.seed()
        db = Database(url)
        with db.session() as s:
            for i in range(3):
                users.create_user(s, username=f"victim{i}", role="clinician", password=GOOD)
        db.dispose()
        srv.start()
        yield srv
    finally:
        srv.stop()
        if schema is not None:
            schema.drop()


def _login(base: str, username: str, password: str) -> httpx.Response:
    with httpx.Client(base_url=base, timeout=60) as c:
        token = csrf_from(c.get("/login").text)
        return c.post("/login", data={"username": username, "password": password,
                                      "csrf_token": token, "next": "/"})


def _audit_actions(server: LiveServer) -> list[str]:
    with server.browser_client("admin", ADMIN_PASSWORD) as adm:
        text = adm.get("/admin/audit.csv").text
    return [row.split(",")[4] for row in text.splitlines()[1:]]


def test_wrong_passwords_lock_the_account(server: LiveServer) -> None:
    for _ in range(5):
        r = _login(server.url, "victim0", "wrong-password-x")
        assert r.status_code == 401 and "Unknown user or wrong password" in r.text
    r = _login(server.url, "victim0", GOOD)  # the right password, while locked
    assert r.status_code == 429
    assert "Too many failed logins: this account is locked for 15 more minutes" in r.text
    assert int(r.headers["retry-after"]) > 800
    assert _login(server.url, "VICTIM0 ", GOOD).status_code == 429  # the same account
    assert _login(server.url, "victim1", GOOD).status_code == 303  # others still log in
    actions = _audit_actions(server)
    assert actions.count("user.lockout") >= 1 and "user.login_locked" in actions


def test_admin_sees_and_clears_the_lock(server: LiveServer) -> None:
    for _ in range(5):
        _login(server.url, "victim2", "wrong-password-x")
    assert _login(server.url, "victim2", GOOD).status_code == 429
    with server.browser_client("admin", ADMIN_PASSWORD) as adm:
        page = adm.get("/admin/users").text
        m = re.search(r'<tr id="user-(\d+)"[^>]*>\s*<td>victim2', page)
        assert m and "locked until" in page
        token = csrf_from(page)
        r = adm.post(f"/admin/users/{m.group(1)}/unlock", data={"csrf_token": token})
        assert r.status_code in (200, 303), r.text
    assert _login(server.url, "victim2", GOOD).status_code == 303
    assert "user.unlock" in _audit_actions(server)


def _rss_kib(pid: int, field: str = "VmRSS") -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {field}")


#: Memory the server may gain during the flood: two Argon2 hashes (2 × 64 MiB) plus
#: request buffers and allocator slack. Without the bound, 40 parallel verifies took
#: about 2.1 GB (0.8 → 2.9 GB).
RSS_BOUND_MIB = 400


def test_parallel_logins_keep_memory_bounded(server: LiveServer) -> None:
    assert server.process is not None
    pid = server.process.pid
    _login(server.url, "clin", PASSWORD)  # warm up: Argon2, templates, the pool
    before = _rss_kib(pid)
    n = 40
    clients = [httpx.Client(base_url=server.url, timeout=120) for _ in range(n)]
    tokens = [csrf_from(c.get("/login").text) for c in clients]
    peak = [before]
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            peak[0] = max(peak[0], _rss_kib(pid))
            stop.wait(0.01)

    barrier = threading.Barrier(n + 1)
    statuses: list[int] = []

    def attempt(i: int) -> None:
        barrier.wait()
        r = clients[i].post("/login", data={
            "username": f"nobody-{i}-{secrets.token_hex(3)}", "password": "wrong-pass-1",
            "csrf_token": tokens[i], "next": "/"})
        statuses.append(r.status_code)

    sampler = threading.Thread(target=sample)
    sampler.start()
    threads = [threading.Thread(target=attempt, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    barrier.wait()
    ok = _login(server.url, "clin", PASSWORD)  # during the flood
    for t in threads:
        t.join()
    stop.set()
    sampler.join()
    for c in clients:
        c.close()
    assert ok.status_code == 303
    assert len(statuses) == n and set(statuses) <= {401, 503}, statuses
    grown_mib = (peak[0] - before) / 1024
    print(f"RSS before {before / 1024:.0f} MiB, peak {peak[0] / 1024:.0f} MiB "
          f"(+{grown_mib:.0f} MiB) for {n} parallel logins")
    assert grown_mib < RSS_BOUND_MIB


def _login_from(base: str, username: str, password: str, forwarded_for: str) -> int:
    with httpx.Client(base_url=base, timeout=60,
                      headers={"X-Forwarded-For": forwarded_for}) as c:
        token = csrf_from(c.get("/login").text)
        return c.post("/login", data={"username": username, "password": password,
                                      "csrf_token": token, "next": "/"}).status_code


@pytest.mark.parametrize("trusted", [False, True], ids=["no-proxy", "behind-proxy"])
def test_client_address_behind_a_reverse_proxy(tmp_path: Path, trusted: bool) -> None:
    """With HIPSTRESS_FORWARDED_ALLOW_IPS naming the proxy, the per-address limit counts
    each forwarded client on its own (one client's failures do not lock the others out);
    without it X-Forwarded-For is ignored, so a client cannot escape the limit by
    sending a different header with every attempt."""
    env = {"HIPSTRESS_LOGIN_ADDRESS_MAX_FAILURES": "3",
           **({"HIPSTRESS_FORWARDED_ALLOW_IPS": "127.0.0.1"} if trusted else {})}
    with running_server("sqlite", tmp_path, env) as srv:
        for i in range(3):  # three accounts, each attempt claiming another client
            assert _login_from(srv.url, f"nobody{i}", "wrong-password-x",
                               f"203.0.113.{i + 1}") == 401
        # the right password of a real account, from a fourth forwarded client
        status = _login_from(srv.url, "clin", PASSWORD, "198.51.100.7")
        assert status == (303 if trusted else 429)
        # a client whose own failures reached the limit is locked either way
        for _ in range(3):
            _login_from(srv.url, "nobody9", "wrong-password-x", "203.0.113.1")
        assert _login_from(srv.url, "clin", PASSWORD, "203.0.113.1") == 429


# --- services, in-process -------------------------------------------------------------


def test_address_limit_and_invalid_names(tmp_path: Path) -> None:
    url, _ = make_database_url("sqlite", tmp_path)
    db = Database(url)
    with db.session() as s:
        users.create_user(s, username="ana", role="clinician", password=GOOD)
        policy = throttle.Policy(address_failures=3)
        for i in range(3):  # different accounts, one address
            assert users.authenticate(s, f"x{i}", "bad-password-1", address="10.0.0.9",
                                      policy=policy) is None
        with pytest.raises(throttle.Locked, match="logins from your address are locked"):
            users.authenticate(s, "ana", GOOD, address="10.0.0.9", policy=policy)
        assert users.authenticate(s, "ana", GOOD, address="10.0.0.10",
                                  policy=policy) is not None
        # names that PostgreSQL could not even query are plain failures
        for bad in ("a\x00b", "\ud800", "x" * 300):
            assert users.authenticate(s, bad, GOOD, address="10.0.0.11") is None
        actions = [e.action for e in audit.recent(s)]
        assert "user.address_lockout" in actions and "user.login_locked" in actions
    db.dispose()


def test_hashing_slots_are_bounded() -> None:
    held = [throttle.hashing_slot(0.01) for _ in range(throttle.HASH_SLOTS)]
    for cm in held:
        cm.__enter__()
    try:
        with pytest.raises(throttle.HashingBusy):
            with throttle.hashing_slot(0.01):
                pass
    finally:
        for cm in held:
            cm.__exit__(None, None, None)
    with throttle.hashing_slot(0.01):
        pass
