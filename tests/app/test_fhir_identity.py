"""FHIR identity and import races (issue 23 item 7), over real HTTP on SQLite and
PostgreSQL: identifiers and urn:uuid names come from ``HIPSTRESS_PUBLIC_URL``, so one
analysis fetched through two Host headers is one record; without the setting they are
still independent of the Host; 20 simultaneous bundles for one new MRN all succeed and
make one patient."""

from __future__ import annotations

import secrets
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.conftest import HIP_A, LiveServer, running_server

PUBLIC = "https://hipstress.hospital.example/"


@pytest.fixture(scope="module")
def public_server(backend: str, tmp_path_factory: pytest.TempPathFactory
                  ) -> Iterator[LiveServer]:
    with running_server(backend, tmp_path_factory.mktemp(f"fhir-id-{backend}"),
                        {"HIPSTRESS_PUBLIC_URL": PUBLIC.rstrip("/")}) as server:
        yield server


def _identity(bundle: dict[str, Any]) -> list[Any]:
    """Every fullUrl, identifier and reference of a bundle."""
    out: list[Any] = []
    for e in bundle["entry"]:
        r = e["resource"]
        out += [e.get("fullUrl"), r.get("identifier"), r.get("subject"), r.get("result"),
                r.get("basedOn"), r.get("extension")]
    return out


def _analysis(c: httpx.Client) -> int:
    pid = c.post("/api/v1/patients", json={"identifier": f"ID-{secrets.token_hex(4)}"}
                 ).json()["id"]
    r = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _fetch(server: LiveServer, aid: int, host: str | None) -> dict[str, Any]:
    headers = {"Host": host} if host else {}
    with server.api() as c:
        r = c.get(f"/api/v1/analyses/{aid}/fhir", headers=headers)
    assert r.status_code == 200, r.text
    return dict(r.json())


def test_identifiers_follow_the_public_url_not_the_host(public_server: LiveServer) -> None:
    with public_server.api() as c:
        aid = _analysis(c)
    plain = _fetch(public_server, aid, None)
    evil = _fetch(public_server, aid, "evil.example.com")
    other = _fetch(public_server, aid, "10.1.2.3:8443")
    assert _identity(plain) == _identity(evil) == _identity(other)
    obs = next(e["resource"] for e in plain["entry"]
               if e["resource"]["resourceType"] == "Observation")
    assert obs["identifier"][0] == {"system": PUBLIC + "api/v1/analyses", "value": str(aid)}
    assert "evil.example.com" not in str(evil) and "127.0.0.1" not in str(plain)


def test_without_public_url_identifiers_ignore_the_host(backend: str, tmp_path: Path
                                                         ) -> None:
    with running_server(backend, tmp_path) as server:
        with server.api() as c:
            aid = _analysis(c)
        plain = _fetch(server, aid, None)
        evil = _fetch(server, aid, "evil.example.com")
    assert _identity(plain) == _identity(evil)
    assert "evil.example.com" not in str(evil)


def test_parallel_imports_of_one_new_mrn_make_one_patient(public_server: LiveServer
                                                          ) -> None:
    with public_server.api() as c:
        aid = _analysis(c)
    collection = _fetch(public_server, aid, None)
    mrn = f"RACE-{secrets.token_hex(4)}"
    entries = []
    for e in collection["entry"]:
        rt = e["resource"]["resourceType"]
        if rt in ("Patient", "Observation"):
            entries.append({**e, "request": {"method": "POST", "url": rt}})
    entries[0]["resource"]["identifier"][0]["value"] = mrn
    bundle = {"resourceType": "Bundle", "type": "transaction", "entry": entries}
    n = 20
    clients = [public_server.api() for _ in range(n)]
    barrier = threading.Barrier(n)
    results: list[tuple[int, str]] = []
    lock = threading.Lock()

    def post(i: int) -> None:
        barrier.wait()
        r = clients[i].post("/api/v1/fhir", json=bundle)
        with lock:
            results.append((r.status_code, r.text))

    threads = [threading.Thread(target=post, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for c in clients:
        c.close()
    statuses = [s for s, _ in results]
    print(f"{n} simultaneous bundles for one new MRN: {sorted(statuses)}")
    assert statuses == [200] * n, [t for s, t in results if s != 200][:3]
    with public_server.api("admin") as c:
        found = c.get("/api/v1/patients", params={"query": mrn}).json()
        assert found["total"] == 1, found
        pid = found["items"][0]["id"]
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == n
