"""MRNs are unique without case and surrounding blanks: ``case-a`` and ``CASE-A`` are one
patient, in the services, over the API and after the migration that added the key
(existing clashes are kept, keyed apart, and reported by patient id), on SQLite and
PostgreSQL."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from alembic import command
from sqlalchemy import create_engine, text

from app.core.db import Database, alembic_config
from app.services.errors import Conflict
from tests.conftest import LiveServer, make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_case_and_blanks_do_not_make_a_new_patient(backend: str, tmp_path: Path) -> None:
    from app.services.patients import PatientData, create_patient, find_by_identifier
    from app.services.users import create_user

    url, schema = make_database_url(backend, tmp_path)
    db = Database(url)
    try:
        db.migrate()
        with db.session() as s:
            user, _ = create_user(s, username="doc", role="clinician")
            p = create_patient(s, PatientData(identifier="case-a"), user=user)
            for clash in ("CASE-A", " Case-A ", "case-A"):
                with pytest.raises(Conflict):
                    create_patient(s, PatientData(identifier=clash), user=user)
            # "ẞ" folds to "ss", and a decomposed "é" equals the composed one
            create_patient(s, PatientData(identifier="STRAẞE-1"), user=user)
            with pytest.raises(Conflict):
                create_patient(s, PatientData(identifier="strasse-1"), user=user)
            create_patient(s, PatientData(identifier="r\u00e9-1"), user=user)
            with pytest.raises(Conflict):
                create_patient(s, PatientData(identifier="RE\u0301-1"), user=user)
            found = find_by_identifier(s, "  CASE-a", user)
            assert found is not None and found.id == p.id and found.identifier == "case-a"
            assert create_patient(s, PatientData(identifier="case-b"), user=user).id != p.id
    finally:
        db.dispose()
        if schema is not None:
            schema.drop()


@pytest.mark.parametrize("backend", BACKENDS)
def test_migration_keeps_and_reports_existing_clashes(backend: str, tmp_path: Path,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    url, schema = make_database_url(backend, tmp_path)
    try:
        command.upgrade(alembic_config(url), "0006")
        engine = create_engine(url)
        with engine.begin() as conn:
            for ident in ("case-a", "CASE-A", "other", " Case-a"):
                conn.execute(text("INSERT INTO patients (identifier, created_at, updated_at) "
                                  "VALUES (:i, CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"),
                             {"i": ident})
        with caplog.at_level(logging.WARNING):
            command.upgrade(alembic_config(url), "head")
        with engine.connect() as conn:
            rows = conn.execute(text("SELECT id, identifier, identifier_key FROM patients "
                                     "ORDER BY id")).all()
        engine.dispose()
        assert [r[1] for r in rows] == ["case-a", "CASE-A", "other", " Case-a"]
        assert rows[0][2] == "case-a" and rows[2][2] == "other"
        assert rows[1][2] == f"case-a\x1f{rows[1][0]}" and rows[3][2].startswith("case-a\x1f")
        warning = " ".join(r.getMessage() for r in caplog.records
                           if r.levelno >= logging.WARNING)
        ids = f"{rows[0][0]}, {rows[1][0]}, {rows[3][0]}"
        assert "1 identifiers" in warning and ids in warning, warning
        assert "case-a" not in warning.lower()  # ids only: no patient values in the log
        command.downgrade(alembic_config(url), "0006")
    finally:
        if schema is not None:
            schema.drop()


def test_api_answers_409_for_the_same_mrn_in_other_case(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/patients", json={"identifier": "mrn-casefold-7"})
        assert r.status_code == 201, r.text
        again = c.post("/api/v1/patients", json={"identifier": "  MRN-CaseFold-7 "})
        assert again.status_code == 409 and "without case" in again.json()["detail"]
        found = c.get("/api/v1/patients", params={"query": "MRN-CASEFOLD-7"}).json()
        assert [p["id"] for p in found["items"]] == [r.json()["id"]]
