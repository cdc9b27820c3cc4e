"""Migration 0010_analysis_side keeps the data: existing analyses get their patient's
recorded side; analyses without a patient or of a patient without a side get none
(SQLite and PostgreSQL)."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from sqlalchemy import create_engine, text

from app.core.db import alembic_config
from tests.conftest import make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
_NOW = "2026-12-01 10:00:00+00:00"


@pytest.mark.parametrize("backend", BACKENDS)
def test_existing_analyses_get_their_patients_side(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    try:
        cfg = alembic_config(url)
        command.upgrade(cfg, "0007_login_throttle")
        engine = create_engine(url)
        with engine.begin() as conn:
            conn.execute(text(
                "INSERT INTO users (id, username, role, is_active, is_service, "
                "must_change_password, session_epoch, created_at) "
                "VALUES (1, 'u', 'clinician', true, false, false, 0, :t)"), {"t": _NOW})
            for pid, side in ((1, "left"), (2, "right"), (3, None)):
                conn.execute(text(
                    "INSERT INTO patients (id, identifier, identifier_key, side, "
                    "created_at, updated_at) VALUES (:id, :mrn, :mrn, :side, :t, :t)"),
                    {"id": pid, "mrn": f"m{pid}", "side": side, "t": _NOW})
            for aid, pid in ((1, 1), (2, 1), (3, 2), (4, 3), (5, None)):
                conn.execute(text(
                    "INSERT INTO analyses (id, patient_id, kind, inputs, results, "
                    "model_version, created_at, created_by) VALUES (:id, :pid, 'hip', "
                    "'{}', '{}', 'v', :t, 1)"), {"id": aid, "pid": pid, "t": _NOW})
        command.upgrade(cfg, "0010_analysis_side")
        with engine.connect() as conn:
            sides = dict(conn.execute(text("SELECT id, side FROM analyses")).all())
            kept = conn.execute(text("SELECT count(*) FROM analyses")).scalar()
        assert sides == {1: "left", 2: "left", 3: "right", 4: None, 5: None}
        assert kept == 5
        command.downgrade(cfg, "0007_login_throttle")
        with engine.connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM analyses")).scalar() == 5
        engine.dispose()
    finally:
        if schema is not None:
            schema.drop()
