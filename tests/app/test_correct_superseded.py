"""Correcting a superseded analysis (issue 19 part 7), through the form over real HTTP:
"Change" on a superseded analysis says so and offers the current one; a submit refused
because someone corrected the analysis meanwhile keeps what was typed (409, the form
again, never a bare error page) and then corrects the current analysis."""

from __future__ import annotations

import re
import secrets

import httpx

from tests.conftest import HIP_A, LiveServer, csrf_from


def _hidden(page: str, name: str) -> str | None:
    m = re.search(rf'<input type="hidden" name="{name}" value="([^"]*)"', page)
    return m.group(1) if m else None


def _value(page: str, name: str) -> str | None:
    m = re.search(rf'<input id="{name}" name="{name}"[^>]*value="([^"]*)"', page, re.S)
    return m.group(1) if m else None


def _form(page: str, **change: float) -> dict[str, str]:
    data = {k: str(v) for k, v in HIP_A.items()}
    data.update({k: str(v) for k, v in change.items()})
    data["csrf_token"] = csrf_from(page)
    for name in ("previous_id", "patient_id"):
        v = _hidden(page, name)
        if v:
            data[name] = v
    return data


def _new_id(r: httpx.Response) -> int:
    assert r.status_code == 303, r.text
    return int(r.headers["location"].rsplit("/", 1)[1])


def test_change_on_superseded_offers_current_and_keeps_typed(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = c.post("/api/v1/patients",
                     json={"identifier": f"SUP-{secrets.token_hex(4)}"}).json()["id"]
        a = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
        b = c.post(f"/api/v1/patients/{pid}/analyses",
                   json={**HIP_A, "ce_deg": 30.0, "previous_id": a}).json()["id"]
    with live_server.browser_client() as web:
        # "Change" on the superseded analysis a: said, and the current one (b) offered
        page = web.get(f"/analyses/new?previous_id={a}")
        assert page.status_code == 200
        text = page.text
        assert 'id="superseded-previous"' in text and f"#{a}</a> is superseded" in text
        assert f'id="current-analysis">#{b}</a>' in text
        assert f'href="/analyses/new?previous_id={b}" id="change-current"' in text
        assert _hidden(text, "previous_id") == str(b)  # the form corrects the current one
        assert _value(text, "ce_deg") == "32"  # with the values of the analysis clicked
        c_id = _new_id(web.post("/analyses/new", data=_form(text, ce_deg=28.0)))
        with live_server.api() as api:
            made = api.get(f"/api/v1/analyses/{c_id}").json()
            assert made["previous_id"] == b and made["inputs"]["ce_deg"] == 28.0

        # the form of c opened; meanwhile someone else corrects c
        text = web.get(f"/analyses/new?previous_id={c_id}").text
        assert 'id="superseded-previous"' not in text
        with live_server.api() as api:
            d = api.post(f"/api/v1/patients/{pid}/analyses",
                         json={**HIP_A, "ce_deg": 29.0, "previous_id": c_id}).json()["id"]
        before = _total(live_server, pid)
        r = web.post("/analyses/new", data=_form(text, ce_deg=27.5, weight_kg=81.0))
        assert r.status_code == 409
        assert 'id="compute"' in r.text  # the form, not an error page
        assert "Not stored yet." in r.text and f'id="current-analysis">#{d}</a>' in r.text
        assert _value(r.text, "ce_deg") == "27.5" and _value(r.text, "weight_kg") == "81.0"
        assert _hidden(r.text, "previous_id") == str(d)
        assert _total(live_server, pid) == before  # nothing stored
        # submitting again corrects the current analysis with what was typed
        e = _new_id(web.post("/analyses/new", data=_form(r.text, ce_deg=27.5,
                                                           weight_kg=81.0)))
        # a submit straight against an old version (a, long superseded): the same
        r = web.post("/analyses/new", data={**_form(text, ce_deg=26.0),
                                            "previous_id": str(a)})
        assert r.status_code == 409 and f'id="current-analysis">#{e}</a>' in r.text
        assert _value(r.text, "ce_deg") == "26.0"
    with live_server.api() as api:
        made = api.get(f"/api/v1/analyses/{e}").json()
        assert made["previous_id"] == d and made["inputs"]["weight_kg"] == 81.0


def _total(server: LiveServer, pid: int) -> int:
    with server.api() as c:
        return int(c.get(f"/api/v1/patients/{pid}/analyses").json()["total"])
