"""Finding patients (accents, case, parts of identifiers) and the analyses list (patient
identifier, side, sorting, paging, superseded mark), over real HTTP."""

from __future__ import annotations

import re
import secrets

import httpx

from tests.conftest import HIP_A, LiveServer


def test_patient_search_ignores_accents_and_case(live_server: LiveServer) -> None:
    tag = secrets.token_hex(3).upper()
    mrn = f"MRN-{tag}-0042"
    with live_server.api("clinician") as c:
        r = c.post("/api/v1/patients", json={"identifier": mrn, "name": "Žiga Šimenc"})
        assert r.status_code == 201, r.text
        pid = r.json()["id"]
        other = c.post("/api/v1/patients", json={"identifier": f"X-{tag}",
                                                 "name": "Zala Novak"}).json()["id"]

        def found(query: str) -> set[int]:
            r = c.get("/api/v1/patients", params={"query": query, "limit": 100})
            assert r.status_code == 200, r.text
            return {p["id"] for p in r.json()["items"]}

        assert pid in found("ziga")
        assert pid in found("IMEN")
        assert pid in found("žiga šimenc")
        assert pid in found("ZIGA  SIMENC")  # inner white space collapsed
        assert pid in found(f"{tag}-00")  # identifier substring, not only a prefix
        assert pid in found(f"mrn-{tag.lower()}")
        assert pid not in found("zala") and other in found("zala")
        assert found("žiga%") == set()  # LIKE wildcards are literal
        assert pid not in found("novak")


def test_name_search_backfill_migration(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from alembic import command
    from sqlalchemy import create_engine, text

    from app.core.db import alembic_config

    url = f"sqlite:///{tmp_path / 'm.db'}"
    cfg = alembic_config(url)
    command.upgrade(cfg, "0002")
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO patients (identifier, name, created_at, updated_at)"
                          " VALUES ('A1', 'Žiga Šimenc', '2026-01-01', '2026-01-01'),"
                          " ('A2', NULL, '2026-01-01', '2026-01-01')"))
    command.upgrade(cfg, "head")
    with engine.connect() as conn:
        rows = dict(conn.execute(text("SELECT identifier, name_search FROM patients")).all())
    assert rows == {"A1": "ziga simenc", "A2": None}
    engine.dispose()


def _row_ids(html: str) -> list[int]:
    return [int(x) for x in re.findall(r'<tr data-id="(\d+)"', html)]


def _listed(c: httpx.Client, **params: str) -> list[int]:
    """The ids of every page of /analyses with ``params``, in order (the live server is
    shared, so other tests' analyses are listed too)."""
    out: list[int] = []
    for page in range(1, 200):
        html = c.get("/analyses", params={**params, "page": str(page)}).text
        out += _row_ids(html)
        if "next →" not in html:
            return out
    raise AssertionError("too many pages")


def _order(ids: list[int], *mine: int) -> list[int]:
    return [i for i in ids if i in mine]


def test_analyses_list_shows_patient_and_sorts(live_server: LiveServer) -> None:
    tag = secrets.token_hex(3)
    with live_server.api("clinician") as c:
        pa = c.post("/api/v1/patients", json={"identifier": f"AAA-{tag}",
                                              "side": "left"}).json()["id"]
        pz = c.post("/api/v1/patients", json={"identifier": f"ZZZ-{tag}",
                                              "side": "right"}).json()["id"]
        first = c.post(f"/api/v1/patients/{pa}/analyses", json=HIP_A).json()
        # a normal hip (wider head, more cover), corrected afterwards: its first
        # version is superseded
        normal = {**HIP_A, "r_mm": 25.0, "ce_deg": 45.0, "weight_kg": None}
        old = c.post(f"/api/v1/patients/{pz}/analyses", json=normal).json()
        new = c.post(f"/api/v1/patients/{pz}/analyses",
                     json={**normal, "ce_deg": 50.0, "previous_id": old["id"]}).json()
        readings = {first["id"]: first["summary"]["reading"],
                    new["id"]: new["summary"]["reading"]}
    assert readings[first["id"]] == "at_risk" and readings[new["id"]] == "normal"

    with live_server.browser_client() as c:
        page = c.get("/analyses").text
        row = page[page.index(f'<tr data-id="{first["id"]}"'):]
        row = row[:row.index("</tr>")]
        assert f">AAA-{tag}</a>" in row and '<td class="side">left</td>' in row
        assert "at risk" in row
        assert f'data-id="{old["id"]}"' not in page  # current only by default
        # superseded ones are listed last: find the page (other tests' analyses share
        # the server)
        everything = next(
            html for n in range(1, 200)
            if f'<tr data-id="{old["id"]}"' in (html := c.get(
                "/analyses", params={"all": "true", "page": str(n)}).text))
        old_row = everything[everything.index(f'<tr data-id="{old["id"]}"'):]
        assert f"superseded by #{new['id']}" in old_row[:old_row.index("</tr>")]
        # default order: current analyses first, newest first
        mine = (first["id"], old["id"], new["id"])
        assert _order(_listed(c, all="true"), *mine) == [new["id"], first["id"], old["id"]]
        assert _order(_listed(c, all="true", order="asc"), *mine) == [
            first["id"], new["id"], old["id"]]

        # by identifier: AAA before ZZZ ascending, the superseded one not pushed last
        assert _order(_listed(c, all="true", sort="identifier", order="asc"), *mine) == [
            first["id"], new["id"], old["id"]]
        assert _order(_listed(c, all="true", sort="identifier", order="desc"), *mine) == [
            new["id"], old["id"], first["id"]]

        # by reading: at risk before normal (most urgent first), reversed ascending
        assert _order(_listed(c, sort="reading"), *mine) == [first["id"], new["id"]]
        assert _order(_listed(c, sort="reading", order="asc"), *mine) == [
            new["id"], first["id"]]
        assert 'aria-sort="descending"' in c.get("/analyses", params={"sort": "reading"}).text
        assert c.get("/analyses", params={"sort": "bogus"}).status_code == 422

        # paging keeps sort and toggle in its links
        for _ in range(2):
            with live_server.api("clinician") as api:
                for _ in range(13):
                    api.post(f"/api/v1/patients/{pa}/analyses", json=HIP_A)
        p1 = c.get("/analyses", params={"all": "true", "sort": "identifier"}).text
        assert len(_row_ids(p1)) == 25
        nxt = re.search(r'href="(\?[^"]*page=2[^"]*)"', p1)
        assert nxt and "sort=identifier" in nxt.group(1) and "all=true" in nxt.group(1)
        p2 = c.get("/analyses" + nxt.group(1).replace("&amp;", "&")).text
        assert set(_row_ids(p2)).isdisjoint(_row_ids(p1))


def test_researcher_sees_no_patient_column(live_server: LiveServer) -> None:
    with live_server.browser_client("res") as c:
        page = c.get("/analyses", params={"sort": "identifier"})
        assert page.status_code == 200
        assert 'id="sort-identifier"' not in page.text and "<th>Side</th>" not in page.text
