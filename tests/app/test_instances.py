"""Two app processes on one PostgreSQL database (what a load balancer spreads requests
over, docs/deployment.md): with the same ``HIPSTRESS_SECRET_KEY`` a session and a CSRF
token of one are accepted by the other, records written through one are read through the
other, a correction made on one marks the other's (cached) PDF superseded, and a viewer
opened through one streams its scene from the other."""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pypdf import PdfReader

from tests.conftest import HIP_A, LiveServer, csrf_from, make_database_url


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, LiveServer]]:
    tmp = tmp_path_factory.mktemp("instances")
    url, schema = make_database_url("postgres", tmp)  # skips without PostgreSQL
    (tmp / "a").mkdir()
    (tmp / "b").mkdir()
    a = LiveServer(database_url=url, data_dir=tmp / "a")
    b = LiveServer(database_url=url, data_dir=tmp / "b")
    try:
        a.seed()
        b.keys = dict(a.keys)
        a.start(timeout=180)
        b.start(timeout=180)  # the same secret key (LiveServer.env), the same database
        yield a, b
    finally:
        a.stop()
        b.stop()
        if schema is not None:
            schema.drop()


def _pdf_text(pdf: bytes) -> str:
    return " ".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf)).pages)


def test_session_and_csrf_of_one_instance_work_on_the_other(
        pair: tuple[LiveServer, LiveServer]) -> None:
    a, b = pair
    assert a.port != b.port
    with a.browser_client() as on_a:
        token = csrf_from(on_a.get("/patients/new").text)
        cookies = dict(on_a.cookies)
    import httpx

    with httpx.Client(base_url=b.url, cookies=cookies, timeout=30,
                      follow_redirects=False) as on_b:
        home = on_b.get("/patients")  # logged in on B, not sent to /login
        assert home.status_code == 200, home.headers.get("location")
        r = on_b.post("/patients/new", data={"identifier": "TWO-INSTANCES-1",
                                             "csrf_token": token})
        assert r.status_code == 303, r.text[:300]
        patient_url = r.headers["location"]
    with a.browser_client() as again:
        assert "TWO-INSTANCES-1" in again.get(patient_url).text
    with httpx.Client(base_url=b.url, cookies=cookies, timeout=30) as forged:
        bad = forged.post("/patients/new", data={"identifier": "TWO-INSTANCES-2",
                                                 "csrf_token": token[:-2] + "xx"})
        assert bad.status_code in (400, 403)


def test_analysis_and_correction_across_instances(pair: tuple[LiveServer, LiveServer]) -> None:
    a, b = pair
    with a.api() as on_a, b.api() as on_b:
        p = on_a.post("/api/v1/patients", json={"identifier": "TWO-INSTANCES-PDF"}).json()
        old = on_a.post(f"/api/v1/patients/{p['id']}/analyses", json=HIP_A)
        assert old.status_code == 201, old.text
        old_id = old.json()["id"]
        read = on_b.get(f"/api/v1/analyses/{old_id}")
        assert read.status_code == 200
        assert read.json()["results"] == old.json()["results"]
        first = on_a.get(f"/api/v1/analyses/{old_id}/report.pdf")  # now cached on A
        assert first.status_code == 200 and "SUPERSEDED" not in _pdf_text(first.content)
        new = on_b.post(f"/api/v1/patients/{p['id']}/analyses",
                        json={**HIP_A, "ce_deg": 30.0, "previous_id": old_id})
        assert new.status_code == 201, new.text
        after = on_a.get(f"/api/v1/analyses/{old_id}/report.pdf")
        assert after.status_code == 200
        assert f"SUPERSEDED by analysis #{new.json()['id']}" in _pdf_text(after.content)
        assert on_a.get(f"/api/v1/analyses/{old_id}").json()["superseded_by"] == \
            new.json()["id"]


def test_viewer_page_from_one_instance_streams_from_the_other(
        pair: tuple[LiveServer, LiveServer]) -> None:
    import websockets

    from tests.app.viewer_support import (
        VISER_SUBPROTOCOL,
        camera_message,
        cookie_header,
        messages_from,
        run_async,
    )

    a, b = pair
    with a.api() as on_a:
        p = on_a.post("/api/v1/patients", json={"identifier": "TWO-INSTANCES-3D"}).json()
        analysis_id = on_a.post(f"/api/v1/patients/{p['id']}/analyses",
                                json=HIP_A).json()["id"]
    with a.browser_client() as on_a:
        page = on_a.get(f"/viewer/analyses/{analysis_id}")
        assert page.status_code == 200
        cookie = cookie_header(on_a)

    async def scene_nodes() -> set[str]:
        url = b.url.replace("http://", "ws://") + f"/viewer/analyses/{analysis_id}"
        names: set[str] = set()
        async with websockets.connect(
                url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
                additional_headers={"Cookie": cookie}, max_size=64 * 2**20) as ws:
            await ws.send(camera_message())
            async for batch in messages_from(ws, 30.0):
                names |= {str(m.get("name")) for m in batch if m.get("name")}
                if any("head" in n or "sphere" in n or "stress" in n for n in names):
                    break
        return names

    names: Any = run_async(scene_nodes())
    assert names, "no scene node came through the other instance"


def test_documentation_names_the_requirements() -> None:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "deployment.md").read_text()
    for needle in ("HIPSTRESS_SECRET_KEY", "HIPSTRESS_DATABASE_URL", "upstream", "/viewer",
                   "hipstress backup", "hipstress restore"):
        assert needle in doc, needle
