"""Migration 0011_import_history keeps existing data and gives analyses imported before
it their import key, so that their file imported again is recognised (SQLite and
PostgreSQL); where one file was imported twice already, only the first keeps the key."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import pytest
from alembic import command
from sqlalchemy import create_engine, text

from app.core.db import alembic_config
from app.services.archive_history import import_key
from tests.conftest import HIP_A, make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
INPUTS = {**HIP_A, "necrosis": None}


@pytest.mark.parametrize("backend", BACKENDS)
def test_imported_analyses_get_their_key(backend: str, tmp_path: Path) -> None:
    url, schema = make_database_url(backend, tmp_path)
    try:
        command.upgrade(alembic_config(url), "0007_login_throttle")
        engine = create_engine(url)
        now = datetime(2026, 12, 1, 9, 30, tzinfo=UTC)
        prov = {"format": "json", "original_id": 17,
                "original_created_at": "2026-11-30T08:00:00+00:00"}
        with engine.begin() as conn:
            conn.execute(text(
                "INSERT INTO users (id, username, role, is_active, is_service, "
                "must_change_password, created_at, session_epoch) "
                "VALUES (1, 'u', 'clinician', true, false, false, :t, 0)"), {"t": now})
            conn.execute(text(
                "INSERT INTO patients (id, identifier, identifier_key, created_at, "
                "updated_at) VALUES (1, 'MIG-1', 'mig-1', :t, :t)"), {"t": now})
            for aid, p in ((1, None), (2, prov), (3, prov)):  # 3: the same file again
                conn.execute(text(
                    "INSERT INTO analyses (id, patient_id, kind, inputs, results, "
                    "model_version, created_at, created_by, provenance) VALUES "
                    "(:id, 1, 'hip', :inputs, '{}', '1.1.0', :t, 1, :prov)"),
                    {"id": aid, "inputs": json.dumps(INPUTS), "t": now,
                     "prov": json.dumps(p) if p else None})
        command.upgrade(alembic_config(url), "0011_import_history")
        with engine.connect() as conn:
            rows = conn.execute(text("SELECT id, import_key, superseded_in_source, inputs "
                                     "FROM analyses ORDER BY id")).all()
        engine.dispose()
        assert [r[0] for r in rows] == [1, 2, 3]  # nothing lost
        expected = import_key(17, datetime(2026, 11, 30, 8, tzinfo=UTC), INPUTS)
        assert [r[1] for r in rows] == [None, expected, None]
        assert [bool(r[2]) for r in rows] == [False, False, False]
        command.downgrade(alembic_config(url), "0007_login_throttle")
    finally:
        if schema is not None:
            schema.drop()
