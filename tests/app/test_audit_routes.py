"""Every route that shows patient data writes its audit row (issue 23 item 11): each is
requested over real HTTP (page session or API key) and the row it wrote is looked up in
the database; a second test lists the application's routes and fails on any route that
takes an analysis or patient and is not walked here."""

from __future__ import annotations

import secrets
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from tests.conftest import HIP_A, LiveServer

#: (client, path template, action, entity): ``{a}`` the analysis, ``{p}`` its patient.
WALK: list[tuple[str, str, str, str]] = [
    ("api", "/api/v1/patients?query={mrn}", "patient.list", ""),
    ("api", "/api/v1/patients/{p}", "patient.read", "patient"),
    ("api", "/api/v1/patients/{p}/analyses", "analysis.list", "patient"),
    ("api", "/api/v1/patients/{p}/export", "patient.export", "patient"),
    ("api", "/api/v1/analyses?limit=2", "analysis.list", ""),
    ("api", "/api/v1/analyses/{a}", "analysis.read", "analysis"),
    ("api", "/api/v1/analyses/{a}/report.pdf", "analysis.report_pdf", "analysis"),
    ("api", "/api/v1/analyses/{a}/fhir", "analysis.fhir", "analysis"),
    ("web", "/patients?q={mrn}", "patient.list", ""),
    ("web", "/patients/{p}", "patient.read", "patient"),
    ("web", "/patients/{p}/export", "patient.export", "patient"),
    ("web", "/patients/{p}/edit", "patient.read", "patient"),
    ("web", "/analyses", "analysis.list", ""),
    ("web", "/analyses/{a}", "analysis.read", "analysis"),
    ("web", "/analyses/{a}/report", "analysis.report", "analysis"),
    ("web", "/analyses/{a}/report.pdf", "analysis.report_pdf", "analysis"),
    ("web", "/analyses/{a}/export.json", "analysis.export_json", "analysis"),
    ("web", "/analyses/{a}/export.csv", "analysis.export_csv", "analysis"),
    ("web", "/analyses/new?patient_id={p}", "patient.read", "patient"),
    ("web", "/analyses/new?previous_id={a}", "analysis.read_for_correction", "analysis"),
    ("web", "/research/nomograms?analysis={a}", "analysis.read_nomogram", "analysis"),
    ("web", "/research/nomograms/reading.json?analysis={a}", "analysis.read_nomogram",
     "analysis"),
    ("web", "/research/nomograms/nomograms.pdf?analysis={a}", "analysis.read_nomogram",
     "analysis"),
    ("web", "/research/nomograms/J1.svg?analysis={a}", "analysis.read_nomogram",
     "analysis"),
    ("web", "/research/muscles?analysis={a}", "analysis.read_geometry", "analysis"),
    ("web", "/research/muscles.csv?analysis={a}", "analysis.read_geometry", "analysis"),
    ("web", "/viewer/analyses/{a}", "analysis.view_3d_page", "analysis"),
    ("web", "/viewer/analyses/{a}/muscles", "analysis.view_3d_page", "analysis"),
    ("web", "/viewer/analyses/{a}/static?playbackPath=/viewer/analyses/{a}/scene.viser",
     "analysis.view_3d_page", "analysis"),
    ("web", "/viewer/analyses/{a}/scene.viser", "analysis.view_3d", "analysis"),
    ("web", "/viewer/analyses/{a}/preview.png", "analysis.view_3d_preview", "analysis"),
]
#: Routes that take an analysis or a patient but show none of its data (writes, the
#: websockets audited in test_audit_complete / test_viewer_ws, the import forms).
NOT_READS = {
    ("POST", "/api/v1/patients/{patient_id}/analyses"),
    ("POST", "/patients/{patient_id}/delete"), ("POST", "/patients/{patient_id}/restore"),
    ("POST", "/patients/{patient_id}/import"),
    ("WS", "/viewer/analyses/{analysis_id}"), ("WS", "/viewer/analyses/{analysis_id}/muscles"),
}


def _count(db: Any, action: str, entity: str, entity_id: int | None) -> int:
    from app.models import AuditEvent

    with db.session() as s:
        q = select(func.count()).select_from(AuditEvent).where(AuditEvent.action == action)
        if entity:
            q = q.where(AuditEvent.entity == entity, AuditEvent.entity_id == entity_id)
        return int(s.scalar(q) or 0)


def test_every_route_showing_patient_data_is_audited(live_server: LiveServer) -> None:
    from app.core.db import Database

    mrn = f"WALK-{secrets.token_hex(4)}"
    with live_server.api() as api:
        p = api.post("/api/v1/patients", json={"identifier": mrn, "name": "Walk"}).json()["id"]
        made = api.post(f"/api/v1/patients/{p}/analyses", json=HIP_A)
        assert made.status_code == 201, made.text
        a = made.json()["id"]
    db = Database(live_server.database_url)
    missing = []
    try:
        with live_server.api() as api, live_server.browser_client() as web:
            for who, template, action, entity in WALK:
                path = template.format(a=a, p=p, mrn=mrn)
                entity_id = {"analysis": a, "patient": p}.get(entity)
                before = _count(db, action, entity, entity_id)
                r = (api if who == "api" else web).get(path, timeout=120)
                assert r.status_code == 200, (path, r.status_code, r.text[:300])
                if _count(db, action, entity, entity_id) <= before:
                    missing.append(f"{who} {path}: no {action}")
    finally:
        db.dispose()
    assert missing == []


def _routes(tmp: Path) -> set[tuple[str, str]]:
    """(method, path) of every GET route and websocket that takes an analysis or a
    patient (in its path or as ``analysis``/``patient_id``/``previous_id``)."""
    from fastapi.routing import APIRoute, APIWebSocketRoute, iter_route_contexts

    from app.core.config import Settings
    from app.main import create_app

    app = create_app(Settings(database_url=f"sqlite:///{tmp / 'routes.db'}", data_dir=tmp,
                              secret_key="s" * 40, environment="test"))
    out = set()
    for ctx in iter_route_contexts(app.routes):  # the included routers' routes too
        r, path = ctx.original_route, str(ctx.path)
        by_path = "{analysis_id}" in path or "{patient_id}" in path
        if isinstance(r, APIWebSocketRoute) and by_path:
            out.add(("WS", path))
        elif isinstance(r, APIRoute) and "GET" in r.methods:
            params = {q.name for q in r.dependant.query_params}
            if by_path or params & {"analysis", "patient_id", "previous_id"}:
                out.add(("GET", path))
    return out


def test_the_walk_covers_every_route_of_a_record(tmp_path: Path) -> None:
    import re

    walked = [template.split("?")[0].replace("{a}", "{analysis_id}").replace(
        "{p}", "{patient_id}") for _, template, _, _ in WALK]
    unwalked = []
    for method, path in sorted(_routes(tmp_path)):
        if (method, path) in NOT_READS:
            continue
        # a path parameter other than the record's (chart, format) matches any value
        pattern = re.sub(r"\\\{(?!analysis_id|patient_id)[a-z_]+\\\}", "[^/]+",
                         re.escape(path))
        if method == "WS" or not any(re.fullmatch(pattern, w) for w in walked):
            unwalked.append(f"{method} {path}")
    assert unwalked == []
