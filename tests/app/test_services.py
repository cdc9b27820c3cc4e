"""Services in-process on a real database: visibility rules, immutability links, audit,
accounts, exports, settings, and the SQLite writer queue under concurrent writes."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import func, select

from app.core.config import Settings
from app.core.db import Database
from app.models import Analysis, AuditEvent
from app.schemas.inputs import HipInputs
from app.services import analyses, audit, patients, report_figures, reports, users
from app.services.errors import Conflict, Forbidden, InvalidInput, NotFound
from tests.conftest import HIP_A, HIP_A_NECROSIS, PASSWORD, make_database_url

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.fixture(params=BACKENDS)
def db(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Database]:
    url, schema = make_database_url(str(request.param), tmp_path)
    database = Database(url)
    database.migrate()
    try:
        yield database
    finally:
        database.dispose()
        if schema is not None:
            schema.drop()


def _people(s: Any) -> dict[str, Any]:
    return {role: users.create_user(s, username=role, role=role, password=PASSWORD)[0]
            for role in ("admin", "clinician", "researcher")}


def test_visibility_rules(db: Database) -> None:
    with db.session() as s:
        u = _people(s)
        other, _ = users.create_user(s, username="clin2", role="clinician",
                                     password=PASSWORD + "x")
        p = patients.create_patient(s, patients.PatientData(identifier="V-1"),
                                    user=u["clinician"])
        a = analyses.create_analysis(s, HipInputs(**HIP_A), user=u["clinician"],
                                     patient_id=p.id)
        anon = analyses.create_analysis(s, HipInputs(**HIP_A), user=u["researcher"])
        # analyses of a patient: clinicians and admins, never researchers
        assert analyses.get_analysis_for_user(s, a.id, other).id == a.id
        assert analyses.get_analysis_for_user(s, a.id, u["admin"]).id == a.id
        with pytest.raises(NotFound):
            analyses.get_analysis_for_user(s, a.id, u["researcher"])
        # anonymous analyses: author and admins
        assert analyses.get_analysis_for_user(s, anon.id, u["researcher"]).id == anon.id
        assert analyses.get_analysis_for_user(s, anon.id, u["admin"]).id == anon.id
        with pytest.raises(NotFound):
            analyses.get_analysis_for_user(s, anon.id, other)
        with pytest.raises(NotFound):
            analyses.get_analysis_for_user(s, 10**6, u["admin"])
        with pytest.raises(Forbidden):
            patients.search_patients(s, u["researcher"])
        with pytest.raises(Forbidden):
            analyses.create_analysis(s, HipInputs(**HIP_A), user=u["researcher"],
                                     patient_id=p.id)
        # soft delete: gone for clinicians, still there for administrators
        patients.delete_patient(s, p.id, user=u["clinician"])
        with pytest.raises(NotFound):
            patients.get_patient_for_user(s, p.id, other)
        with pytest.raises(NotFound):
            analyses.get_analysis_for_user(s, a.id, other)
        assert patients.get_patient_for_user(s, p.id, u["admin"]).is_deleted
        assert analyses.get_analysis_for_user(s, a.id, u["admin"]).id == a.id
        assert [x.id for x in analyses.list_analyses_for_user(s, other)[0]] == []
        listed, total = patients.search_patients(s, u["admin"], include_deleted=True)
        assert total == 1 and listed[0].id == p.id
        assert patients.search_patients(s, u["admin"])[1] == 0
        with pytest.raises(Conflict):  # no new analyses on a deleted record
            analyses.create_analysis(s, HipInputs(**HIP_A), user=u["admin"],
                                     previous_id=a.id)
        with pytest.raises(Forbidden):
            patients.restore_patient(s, p.id, user=other)
        patients.restore_patient(s, p.id, user=u["admin"])
        assert patients.get_patient_for_user(s, p.id, other).id == p.id


def test_changes_link_and_never_overwrite(db: Database) -> None:
    with db.session() as s:
        u = _people(s)
        p = patients.create_patient(s, patients.PatientData(identifier="C-1"),
                                    user=u["clinician"])
        a = analyses.create_analysis(s, HipInputs(**HIP_A), user=u["clinician"],
                                     patient_id=p.id)
        b = analyses.create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": 21}),
                                     user=u["clinician"], previous_id=a.id)
        c = analyses.create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": 22}),
                                     user=u["clinician"], previous_id=b.id)
        assert b.patient_id == p.id and c.previous_id == b.id
        assert [h.id for h in analyses.history(s, c, u["clinician"])] == [b.id, a.id]
        s.expire_all()
        assert s.get(Analysis, a.id).inputs["ce_deg"] == 32.0  # type: ignore[union-attr]
        assert s.scalar(select(func.count()).select_from(Analysis)) == 3
        q = patients.create_patient(s, patients.PatientData(identifier="C-2"),
                                    user=u["clinician"])
        with pytest.raises(InvalidInput):
            analyses.create_analysis(s, HipInputs(**HIP_A), user=u["clinician"],
                                     patient_id=q.id, previous_id=a.id)
        with pytest.raises(Conflict):
            patients.create_patient(s, patients.PatientData(identifier="C-1"),
                                    user=u["clinician"])


def test_audit_trail_has_ids_not_personal_data(db: Database) -> None:
    with db.session() as s:
        u = _people(s)
        p = patients.create_patient(
            s, patients.PatientData(identifier="A-77", name="Zala Hribar"),
            user=u["clinician"])
        a = analyses.create_analysis(s, HipInputs(**HIP_A), user=u["clinician"],
                                     patient_id=p.id)
        audit.record_access(s, user=u["admin"], action="analysis.read", entity="analysis",
                            entity_id=a.id)
        events = audit.recent(s)
        actions = [(e.actor, e.action, e.entity, e.entity_id) for e in events[:3]]
        assert actions == [("admin", "analysis.read", "analysis", a.id),
                           ("clinician", "analysis.create", "analysis", a.id),
                           ("clinician", "patient.create", "patient", p.id)]
        text = " ".join(f"{e.actor} {e.action} {e.entity}" for e in s.scalars(
            select(AuditEvent)))
        assert "Zala" not in text and "A-77" not in text


def test_accounts_and_keys(db: Database) -> None:
    with db.session() as s:
        assert users.ensure_admin(s, None) is not None  # one-time password generated
        assert users.ensure_admin(s, None) is None  # only on an empty database
        admin = users.get_user(s, "admin")
        assert admin.must_change_password
        assert users.authenticate(s, "admin", "wrong") is None
        with pytest.raises(InvalidInput):
            users.create_user(s, username="x y", role="clinician")
        with pytest.raises(InvalidInput):
            users.create_user(s, username="z", role="surgeon")
        u, pw = users.create_user(s, username="doc", role="clinician")
        assert users.authenticate(s, "doc", pw) is not None
        with pytest.raises(InvalidInput):
            users.change_password(s, u, current="nope", new="orchid-lantern-9")
        with pytest.raises(InvalidInput):
            users.change_password(s, u, current=pw, new="short")
        users.change_password(s, u, current=pw, new="orchid-lantern-9")
        assert users.authenticate(s, "doc", "orchid-lantern-9") is not None
        assert users.authenticate(s, "doc", pw) is None
        k = users.create_api_key(s, name="his", role="researcher")
        stored = users.list_api_keys(s)[0]
        assert stored.key_hash != k.key and k.key not in stored.prefix + stored.key_hash
        svc = users.user_for_api_key(s, k.key)
        assert svc is not None and svc.role == "researcher" and svc.is_service
        assert users.authenticate(s, "api:his", "") is None  # service accounts cannot log in
        users.revoke_api_key(s, name="his")
        assert users.user_for_api_key(s, k.key) is None
        assert users.user_for_api_key(s, "") is None


def test_concurrent_writers_on_sqlite(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'c.db'}")
    db.migrate()
    with db.session() as s:
        doc, _ = users.create_user(s, username="doc", role="clinician", password=PASSWORD)
        pid = patients.create_patient(s, patients.PatientData(identifier="W-1"), user=doc).id
    errors: list[BaseException] = []

    def work() -> None:
        try:
            for _ in range(15):
                with db.session() as s:
                    user = users.get_user(s, "doc")
                    analyses.create_analysis(s, HipInputs(**HIP_A), user=user,
                                             patient_id=pid)
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(Analysis)) == 120
    db.dispose()


def test_csv_export_rows_and_units(db: Database) -> None:
    with db.session() as s:
        u = _people(s)
        a = analyses.create_analysis(s, HipInputs(**HIP_A_NECROSIS), user=u["clinician"])
        public = analyses.analysis_public(a)
    rows = {k: (v, unit) for k, v, unit in (
        line.split(",", 2) for line in reports.export_csv(public).splitlines()[1:]
        if line.count(",") >= 2 and not line.startswith("results.classification"))}
    assert rows["inputs.ce_deg"] == ("32.0", "deg")
    assert rows["inputs.necrosis.size_deg"] == ("28.0", "deg")
    assert rows["results.force.R_components_bw.0"][1] == "1"
    assert rows["results.stress.gradient_index_bw"][1] == "m^-3"
    assert rows["results.necrosis_stress.pmax_mpa"][1] == "MPa"
    assert rows["results.force.group_tensions_bw_per_m2.middle"][1] == "m^-2"
    assert rows["results.body_weight_n"][1] == "N"
    assert float(rows["results.stress.pmax_bw"][0]) == pytest.approx(
        public["results"]["stress"]["pmax_bw"])


def test_settings(tmp_path: Path) -> None:
    s = Settings(database_url="postgresql://u@h/db", data_dir=tmp_path)
    assert s.database_url == "postgresql+psycopg://u@h/db" and not s.is_sqlite
    key = Settings(data_dir=tmp_path).resolved_secret_key()
    assert len(key) >= 32 and Settings(data_dir=tmp_path).resolved_secret_key() == key
    assert (tmp_path / "secret_key").stat().st_mode & 0o077 == 0
    with pytest.raises(ValueError, match="HIPSTRESS_SECRET_KEY"):
        Settings(environment="production", data_dir=tmp_path / "new").resolved_secret_key()
    with pytest.raises(ValueError, match="32"):
        Settings(environment="production", secret_key="short").resolved_secret_key()


def test_figure_prefetch_fills_the_cache(db: Database) -> None:
    import time

    with db.session() as s:
        u = _people(s)
        # inputs of their own, so that no other test has drawn these pictures already
        a = analyses.create_analysis(s, HipInputs(**{**HIP_A_NECROSIS, "x_mm": 17.3}),
                                     user=u["clinician"])
    report_figures._figure_cache.data.clear()
    if report_figures._figures_module() is None:
        pytest.skip("app.figures not available")
    assert reports.prefetch_figures(a) is True
    assert reports.prefetch_figures(a) is False  # already queued
    for _ in range(600):  # wait for the background thread (not a timing assertion)
        if report_figures._figure_cache.get(report_figures._figure_key(a, True, None)) is not None:
            break
        time.sleep(0.05)
    figs = reports.figures_for(a, pngs=True)
    assert figs["map_top"].startswith("data:image/svg+xml;base64,")
    assert reports.prefetch_figures(a) is False  # cached now
