"""The PDF report with pictures drawn once per analysis (app.services.figure_cache): the
pictures kept on disk are the bytes a fresh drawing gives, a PDF built from them is the
same two A4 pages as one built from fresh drawings, a correction shows on every page of
the old analysis' PDF although its pictures come from the cache, and WeasyPrint lays the
report out in one pass. In-process on SQLite, as the report.pdf routes call it."""

from __future__ import annotations

import io
import json
import logging
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pypdf import PdfReader

from app.core.db import Database
from app.models import Analysis, User
from app.schemas.inputs import HipInputs
from app.services import analyses, figure_cache, patients, report_figures, reports, users
from app.web.render import make_templates
from tests.conftest import HIP_A, HIP_A_NECROSIS, ROOT, LiveServer

pytest.importorskip("weasyprint")

A4_PT = (595.28, 841.89)


@pytest.fixture()
def disk(tmp_path: Path) -> Iterator[Path]:
    """A picture cache in a fresh data directory, memory caches empty (a new process)."""
    _forget_memory()
    figure_cache.configure(tmp_path)
    try:
        yield tmp_path / "figures"
    finally:
        figure_cache.configure(None)
        _forget_memory()


def _forget_memory() -> None:
    report_figures._figure_cache.data.clear()
    reports._pdf_cache.data.clear()


def _env() -> Any:
    return make_templates(str(ROOT / "templates")).env


def _clinician(s: Any, name: str) -> Any:
    user, _ = users.create_user(s, username=name, role="clinician",
                                password="figure-kestrel-29")
    return user


def _pages(pdf: bytes) -> list[str]:
    return [p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages]


def _sizes(pdf: bytes) -> list[tuple[float, float]]:
    return [(round(float(p.mediabox.width), 2), round(float(p.mediabox.height), 2))
            for p in PdfReader(io.BytesIO(pdf)).pages]


def test_cached_pictures_are_the_bytes_of_a_fresh_drawing(sqlite_db: Database, disk: Path) -> None:
    import app.figures as figs

    with sqlite_db.session() as s:
        user = _clinician(s, "cache-bytes")
        p = patients.create_patient(s, patients.PatientData(identifier="CACHE-1",
                                                            side="left"), user=user)
        a = analyses.create_analysis(s, HipInputs(**HIP_A_NECROSIS), user=user,
                                     patient_id=p.id)
        drawn = reports.figures_for(a, pngs=True, side="left")
        files = list(disk.glob("*.json"))
        assert [f.name.split("-")[0] for f in files] == [str(a.id)]  # id + content hash
        _forget_memory()  # a restart: memory empty, the files stay
        again = reports.figures_for(a, pngs=True, side="left")
        fresh = {
            "svg": figs.frontal_section_svg(a.inputs, a.results, with_necrosis=False,
                                            side="left"),
            "svg_necrosis": figs.frontal_section_svg(a.inputs, a.results,
                                                     with_necrosis=True, side="left"),
            "map_top": figs.svg_data_uri(figs.stress_map_svg(
                a.inputs, a.results, view="top", with_necrosis=True, side="left")),
            "map_frontal": figs.svg_data_uri(figs.stress_map_svg(
                a.inputs, a.results, view="frontal", with_necrosis=True, side="left")),
        }
    assert all(fresh.values())
    for name, value in fresh.items():
        assert again[name].encode() == value.encode(), name  # byte for byte
        assert drawn[name] == value, name
    assert json.loads(files[0].read_bytes()) == fresh
    # the side is in the key: the right-hip convention is another picture, not this one
    assert report_figures._figure_key(a, True, "left") != report_figures._figure_key(a, True, None)
    assert (files[0].stat().st_mode & 0o777) == 0o600


def test_pdf_from_cached_pictures_is_the_same_two_a4_pages(sqlite_db: Database, disk: Path) -> None:
    env = _env()
    with sqlite_db.session() as s:
        user = _clinician(s, "cache-pages")
        p = patients.create_patient(s, patients.PatientData(identifier="CACHE-2",
                                                            side="right"), user=user)
        a = analyses.create_analysis(s, HipInputs(**HIP_A_NECROSIS), user=user,
                                     patient_id=p.id)
        fresh = reports.report_pdf(env, s, a, user, base_dir=ROOT)  # draws, writes disk
        assert list(disk.glob("*.json"))
        _forget_memory()
        cached = reports.report_pdf(env, s, a, user, base_dir=ROOT)  # pictures from disk
        pmax = reports.result_rows(a.results, "necrosis_stress")
    assert _sizes(fresh) == _sizes(cached) == [A4_PT, A4_PT]
    assert _pages(cached) == _pages(fresh)
    first, second = _pages(cached)
    # page 1: the numbers and the reading; page 2: the pictures with their texts
    assert "Clinical reading of the necrotic head" in first
    assert next(r.value for r in pmax if r.key == "pmax_bw") in first
    assert "Frontal section" in second and "View from above" in second
    assert all("CACHE-2" in page for page in (first, second))  # the running head


def test_correction_shows_on_every_page_although_pictures_are_cached(
        sqlite_db: Database, disk: Path) -> None:
    env = _env()
    with sqlite_db.session() as s:
        user = _clinician(s, "cache-correct")
        p = patients.create_patient(s, patients.PatientData(identifier="CACHE-3"),
                                    user=user)
        old = analyses.create_analysis(s, HipInputs(**HIP_A), user=user, patient_id=p.id)
        before = reports.report_pdf(env, s, old, user, base_dir=ROOT)
        assert list(disk.glob(f"{old.id}-*.json"))  # its pictures are on disk now
        new = analyses.create_analysis(s, HipInputs(**{**HIP_A, "ce_deg": 30.0}), user=user,
                                       previous_id=old.id)
        old_id, new_id, uid = old.id, new.id, user.id
    _forget_memory()  # as in another process: only the disk cache remains
    with sqlite_db.session() as s:
        fresh = s.get(Analysis, old_id)  # superseded_by read fresh from the database
        corrected = s.get(Analysis, new_id)
        reader = s.get(User, uid)
        assert fresh is not None and corrected is not None and reader is not None
        assert fresh.superseded_by == new_id
        after = reports.report_pdf(env, s, fresh, reader, base_dir=ROOT)
        # the new analysis' report names the one it corrects
        new_pdf = reports.report_pdf(env, s, corrected, reader, base_dir=ROOT)
    assert all("SUPERSEDED" not in page and "Superseded" not in page
               for page in _pages(before))
    pages = _pages(after)
    assert len(pages) == 2 and _sizes(after) == [A4_PT, A4_PT]
    assert all(f"SUPERSEDED by analysis #{new_id}" in page for page in pages)
    assert f"Superseded by analysis #{new_id} of" in pages[0]
    assert f"corrects analysis #{old_id}" in " ".join(_pages(new_pdf))
    assert "32.0 → 30.0" in " ".join(_pages(new_pdf))


def test_weasyprint_lays_the_report_out_in_one_pass(sqlite_db: Database,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    env = _env()
    _forget_memory()
    with sqlite_db.session() as s:
        user = _clinician(s, "cache-layout")
        a = analyses.create_analysis(s, HipInputs(**HIP_A_NECROSIS), user=user)
        with caplog.at_level(logging.INFO, logger="weasyprint.progress"):
            pdf = reports.report_pdf(env, s, a, user, base_dir=ROOT)
    steps = [r.getMessage() for r in caplog.records if r.name == "weasyprint.progress"]
    made = [m for m in steps if m.startswith("Step 5 - Creating layout - Page")]
    assert made == ["Step 5 - Creating layout - Page 1", "Step 5 - Creating layout - Page 2"]
    assert not [m for m in steps if "Repagination" in m]
    assert len(_pages(pdf)) == 2


def test_concurrent_writers_leave_one_whole_entry(tmp_path: Path) -> None:
    # two processes (here threads with their own FigureCache) drawing one analysis
    value = {"svg": "<svg>" + "x" * 200_000 + "</svg>", "map_top": None}
    caches = [figure_cache.FigureCache(tmp_path / "figures") for _ in range(4)]
    threads = [threading.Thread(target=c.put, args=("7-abc", value)) for c in caches]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [p.name for p in (tmp_path / "figures").iterdir()] == ["7-abc.json"]
    assert caches[0].get("7-abc") == value


def test_damaged_entry_is_drawn_again_and_the_cache_is_bounded(sqlite_db: Database,
                                                                disk: Path) -> None:
    with sqlite_db.session() as s:
        user = _clinician(s, "cache-damage")
        a = analyses.create_analysis(s, HipInputs(**HIP_A), user=user)
        good = reports.figures_for(a, pngs=True)
        (entry,) = disk.glob("*.json")
        entry.write_bytes(b'{"svg": "<svg')  # a torn or damaged file
        _forget_memory()
        assert reports.figures_for(a, pngs=True) == good
    assert json.loads(entry.read_bytes()) == good  # rewritten whole
    small = figure_cache.FigureCache(disk, max_bytes=3 * entry.stat().st_size)
    for i in range(6):
        small.put(f"{i}-k", good)
        small.evict()
    left = {p.name for p in disk.glob("*.json")}
    assert len(left) <= 3 and "5-k.json" in left and "0-k.json" not in left


def test_server_keeps_the_pictures_in_its_data_dir(live_server: LiveServer) -> None:
    # over real HTTP: the app configures the disk cache at start-up
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": f"CACHE-HTTP-{id(c)}"}).json()
        r = c.post(f"/api/v1/patients/{pid['id']}/analyses", json=HIP_A_NECROSIS)
        assert r.status_code == 201, r.text
        aid = r.json()["id"]
        assert not list((live_server.data_dir / "figures").glob(f"{aid}-*.json"))
        first = c.get(f"/api/v1/analyses/{aid}/report.pdf")
        assert first.status_code == 200
        (entry,) = (live_server.data_dir / "figures").glob(f"{aid}-*.json")
        assert set(json.loads(entry.read_bytes())) == {"svg", "svg_necrosis", "map_top",
                                                       "map_frontal"}
        fix = c.post(f"/api/v1/patients/{pid['id']}/analyses",
                     json={**HIP_A_NECROSIS, "ce_deg": 30.0, "previous_id": aid})
        assert fix.status_code == 201, fix.text
        again = c.get(f"/api/v1/analyses/{aid}/report.pdf")
    assert "SUPERSEDED" not in " ".join(_pages(first.content))
    pages = _pages(again.content)
    assert len(pages) == 2
    assert all(f"SUPERSEDED by analysis #{fix.json()['id']}" in p for p in pages)


def test_warm_up_prints_a_whole_report_and_keeps_no_picture(
        disk: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO):
        reports.warm_up(ROOT, env=_env())
    assert not [r for r in caplog.records if r.name == "hipstress.reports"]  # no failure
    made = [r.getMessage() for r in caplog.records if r.name == "weasyprint.progress"
            and r.getMessage().startswith("Step 5 - Creating layout - Page")]
    assert len(made) == 2  # the two pages of a report, not a line of text
    assert not list(disk.glob("*.json")) and not report_figures._figure_cache.data
