"""``hipstress restore`` of a JSON backup between SQLite and PostgreSQL: every row is
checked against the target's limits before anything is written, the restore is one
transaction (a failure leaves the target empty, so a retry is not refused), and no
secret reaches the terminal (CLI subprocesses, a real PostgreSQL)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, inspect, text

from tests.conftest import HIP_A, HIPSTRESS, ROOT, make_database_url, need_postgres

pytestmark = pytest.mark.postgres

_QUERIES = {
    "users": "SELECT id, username, role, password_hash, is_service FROM users",
    "api_keys": "SELECT id, name, key_hash, user_id FROM api_keys",
    "patients": "SELECT id, identifier, name FROM patients",
    "analyses": "SELECT id, patient_id, previous_id, model_version FROM analyses",
    "audit_events": "SELECT id, action, entity, entity_id, channel FROM audit_events",
}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([HIPSTRESS, *args], env=env, capture_output=True, text=True,
                          timeout=300)


def _snapshot(url: str) -> dict[str, list[tuple[Any, ...]]]:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return {t: sorted(tuple(r) for r in conn.execute(text(q)))
                    for t, q in _QUERIES.items()}
    finally:
        engine.dispose()


def _tables(url: str) -> list[str]:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return inspect(conn).get_table_names()
    finally:
        engine.dispose()


def _source(tmp: Path) -> str:
    """A SQLite database with accounts (4 password hashes), keys, a patient, analyses
    and a service account whose name is longer than PostgreSQL's column allows."""
    from app.core.db import Database
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis
    from app.services.patients import PatientData, create_patient
    from app.services.users import create_api_key, create_user, ensure_admin

    url = f"sqlite:///{tmp / 'source.db'}"
    db = Database(url)
    with db.session() as s:
        ensure_admin(s, "kestrel-hip-2026")
        doc, _ = create_user(s, username="doc", role="clinician", password="a-long-password-1")
        create_user(s, username="res", role="researcher", password="a-long-password-2")
        create_user(s, username="김민수", role="clinician", password="a-long-password-3")
        create_api_key(s, name="k" * 60, role="clinician")
        p = create_patient(s, PatientData(identifier="RST-1", name="Žiga Novak"), user=doc)
        a = create_analysis(s, HipInputs(**HIP_A), user=doc, patient_id=p.id)
        create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": 30.0}), user=doc,
                        previous_id=a.id)
        # made before key names were limited to 60: "api:" + 64 characters
        s.execute(text("INSERT INTO users (username, username_key, role, is_service, "
                       "is_active, must_change_password, session_epoch, created_at) VALUES "
                       "(:u, :u, 'clinician', 1, 1, 0, 0, CURRENT_TIMESTAMP)"),
                  {"u": "api:" + "x" * 64})
        s.commit()
    db.dispose()
    return url


def _secrets(url: str) -> list[str]:
    snap = _snapshot(url)
    return [r[3] for r in snap["users"] if r[3]] + [r[2] for r in snap["api_keys"]]


def test_sqlite_to_postgres_and_back(tmp_path: Path) -> None:
    need_postgres()
    src = _source(tmp_path)
    hashes = _secrets(src)
    assert len(hashes) == 5  # 4 password hashes, 1 key hash
    dump = tmp_path / "source.json"
    p = _cli("backup", str(dump), "--database-url", src, "--format", "json")
    assert p.returncode == 0, p.stderr
    target, schema = make_database_url("postgres", tmp_path)
    assert schema is not None
    try:
        for _attempt in range(2):  # a retry is refused for the same reason, not "not empty"
            p = _cli("restore", str(dump), "--database-url", target)
            assert p.returncode == 2, p.stderr
            assert "users row" in p.stderr and "column username: 68 characters, the " \
                "target allows 64" in p.stderr and "nothing was written" in p.stderr
            assert "not empty" not in p.stderr
            assert not any(h in p.stderr + p.stdout for h in hashes)
            assert "Traceback" not in p.stderr
            assert _tables(target) == []
        # the long name fixed in the source: the restore goes through
        engine = create_engine(src)
        with engine.begin() as conn:
            conn.execute(text("UPDATE users SET username = 'api:short', username_key = "
                              "'api:short' WHERE length(username) > 64"))
        engine.dispose()
        p = _cli("backup", str(dump), "--database-url", src, "--format", "json")
        assert p.returncode == 0, p.stderr
        p = _cli("restore", str(dump), "--database-url", target)
        assert p.returncode == 0, p.stderr
        assert not any(h in p.stderr + p.stdout for h in hashes)
        assert _snapshot(target) == _snapshot(src)
        # and back: PostgreSQL → a fresh SQLite
        back = tmp_path / "pg.json"
        p = _cli("backup", str(back), "--database-url", target, "--format", "json")
        assert p.returncode == 0, p.stderr
        again = f"sqlite:///{tmp_path / 'again.db'}"
        p = _cli("restore", str(back), "--database-url", again)
        assert p.returncode == 0, p.stderr
        assert _snapshot(again) == _snapshot(src)
        # both serve: the restored PostgreSQL takes new rows after the restored ids
        from app.core.db import Database
        from app.services.users import create_user

        db = Database(target)
        with db.session() as s:
            u, _ = create_user(s, username="after", role="researcher",
                               password="a-long-password-4")
            assert u.id > max(r[0] for r in _snapshot(src)["users"])
        db.dispose()
    finally:
        schema.drop()


@pytest.mark.parametrize("kind", ["sqlite", "postgres"])
def test_a_failure_while_writing_leaves_the_target_empty(kind: str, tmp_path: Path) -> None:
    # a row that passes the checks but breaks a constraint (a duplicated primary key)
    # fails the one transaction: no table, no row is left behind
    src = _source(tmp_path)
    engine = create_engine(src)
    with engine.begin() as conn:
        conn.execute(text("UPDATE users SET username = 'api:short', username_key = "
                          "'api:short' WHERE length(username) > 64"))
    engine.dispose()
    dump = tmp_path / "source.json"
    assert _cli("backup", str(dump), "--database-url", src, "--format",
                "json").returncode == 0
    data = json.loads(dump.read_text())
    rows = data["tables"]["analyses"]["rows"]
    rows.append(list(rows[0]))
    dump.write_text(json.dumps(data))
    target, schema = make_database_url(kind, tmp_path / "t" if kind == "sqlite" else tmp_path)
    (tmp_path / "t").mkdir(exist_ok=True)
    try:
        p = _cli("restore", str(dump), "--database-url", target)
        assert p.returncode == 2, p.stderr
        assert "the restore failed in table analyses" in p.stderr
        assert "nothing was written" in p.stderr and "Traceback" not in p.stderr
        assert not any(h in p.stderr for h in _secrets(src))
        assert _tables(target) == []
    finally:
        if schema is not None:
            schema.drop()
