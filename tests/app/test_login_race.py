"""Parallel guessing (issue 23 item 4): the lock-out check and the count are one step,
so at most the configured number of wrong passwords is verified per window, whatever
the number of simultaneous requests and server instances (two servers on one database
here, on SQLite and PostgreSQL); user names are unique regardless of case; user and API
key names refuse bidirectional controls."""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app.core.db import Database
from app.services import users
from app.services.errors import Conflict, InvalidInput
from tests.conftest import LiveServer, csrf_from, make_database_url

GOOD = "orchid-lantern-9"
LIMIT = 5  # the default per-account limit


@pytest.fixture(scope="module")
def servers(backend: str, tmp_path_factory: pytest.TempPathFactory
            ) -> Iterator[list[LiveServer]]:
    """Two server processes on one database (two instances behind a load balancer)."""
    tmp = tmp_path_factory.mktemp(f"login-race-{backend}")
    url, schema = make_database_url(backend, tmp)
    first = LiveServer(database_url=url, data_dir=tmp)
    second = LiveServer(database_url=url, data_dir=tmp)
    try:
        first.seed()
        db = Database(url)
        with db.session() as s:
            for name in ("target0", "target1", "target2"):
                users.create_user(s, username=name, role="clinician", password=GOOD)
        db.dispose()
        first.start(timeout=180)
        second.start(timeout=180)
        yield [first, second]
    finally:
        second.stop()
        first.stop()
        if schema is not None:
            schema.drop()


def _flood(servers: list[LiveServer], username: str, passwords: list[str]
           ) -> list[tuple[str, int]]:
    """Post every password at once (alternating between the servers): (password,
    status) of each."""
    n = len(passwords)
    clients = [httpx.Client(base_url=servers[i % len(servers)].url, timeout=120)
               for i in range(n)]
    tokens = [csrf_from(c.get("/login").text) for c in clients]
    barrier = threading.Barrier(n)
    results: list[tuple[str, int]] = []
    lock = threading.Lock()

    def attempt(i: int) -> None:
        barrier.wait()
        r = clients[i].post("/login", data={"username": username, "password": passwords[i],
                                            "csrf_token": tokens[i], "next": "/"})
        with lock:
            results.append((passwords[i], r.status_code))

    threads = [threading.Thread(target=attempt, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for c in clients:
        c.close()
    assert len(results) == n
    return results


def test_forty_parallel_wrong_passwords_verify_at_most_five(servers: list[LiveServer]
                                                            ) -> None:
    results = _flood(servers, "target0", [f"wrong-password-{i}" for i in range(40)])
    counts = Counter(status for _, status in results)
    print(f"40 simultaneous wrong logins over 2 instances: {dict(counts)}")
    assert set(counts) <= {401, 429}, counts
    assert counts[401] <= LIMIT and counts[429] >= 40 - LIMIT
    # and the account stays locked, even for the right password
    with httpx.Client(base_url=servers[1].url, timeout=60) as c:
        token = csrf_from(c.get("/login").text)
        r = c.post("/login", data={"username": "TARGET0", "password": GOOD,
                                   "csrf_token": token, "next": "/"})
    assert r.status_code == 429


def test_the_right_password_among_parallel_guesses(servers: list[LiveServer]) -> None:
    """29 wrong and 1 right at once: the right one logs in only if it was among the
    first five attempts counted (its success then clears the count, as any successful
    login does), else it is refused with the others."""
    passwords = [f"wrong-password-{i}" for i in range(29)]
    passwords.insert(13, GOOD)
    results = _flood(servers, "target1", passwords)
    counts = Counter(status for _, status in results)
    right = next(status for pw, status in results if pw == GOOD)
    print(f"29 wrong + 1 right at once: {dict(counts)}, the right one {right}")
    assert set(counts) <= {303, 401, 429}, counts
    if right == 303:
        # at most 4 wrong ones before it, then at most 5 after the cleared count
        assert counts[401] <= 2 * LIMIT - 1
    else:
        assert right == 429 and counts[401] <= LIMIT


def test_user_names_unique_regardless_of_case(servers: list[LiveServer]) -> None:
    db = Database(servers[0].database_url)
    try:
        with db.session() as s:
            with pytest.raises(Conflict, match="regardless of case"):
                users.create_user(s, username="Target2", role="clinician", password=GOOD)
            assert users.get_user(s, "TARGET2").username == "target2"
            for bad in ("admin\u202enimda", "eve\u2066x", "a\u200fb"):
                with pytest.raises(InvalidInput, match="bidirectional control"):
                    users.create_user(s, username=bad, role="clinician", password=GOOD)
                with pytest.raises(InvalidInput, match="bidirectional control"):
                    users.create_api_key(s, name=bad, role="clinician")
    finally:
        db.dispose()


def test_bidi_names_refused_over_http(servers: list[LiveServer]) -> None:
    """The administrator's form answers with the message, and no account is made."""
    with servers[0].browser_client("admin", "kestrel-hip-2026") as adm:
        page = adm.get("/admin/users").text
        r = adm.post("/admin/users", data={"username": "zed\u202eoof", "role": "clinician",
                                           "csrf_token": csrf_from(page)})
        assert r.status_code in (400, 422), r.status_code
        assert "bidirectional control" in r.text
        assert "zed\u202eoof" not in adm.get("/admin/users").text


def test_success_gives_the_address_its_attempt_back(tmp_path: Path) -> None:
    """Only failures count against an address: a login that succeeds on the attempt that
    reached the address limit does not leave the address locked."""
    from app.services import throttle

    db = Database(f"sqlite:///{tmp_path / 'a.db'}")
    policy = throttle.Policy(address_failures=3)
    with db.session() as s:
        users.create_user(s, username="ana", role="clinician", password=GOOD)
        for i in range(2):
            assert users.authenticate(s, f"x{i}", "bad-password-1", address="10.0.0.9",
                                      policy=policy) is None
        assert users.authenticate(s, "ana", GOOD, address="10.0.0.9", policy=policy)
        assert users.authenticate(s, "ANA", GOOD, address="10.0.0.9", policy=policy)
        assert users.authenticate(s, "x9", "bad-password-1", address="10.0.0.9",
                                  policy=policy) is None  # the third failure locks
        with pytest.raises(throttle.Locked, match="from your address"):
            users.authenticate(s, "ana", GOOD, address="10.0.0.9", policy=policy)
    db.dispose()
