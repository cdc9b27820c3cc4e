"""Times in the clinic's zone and the institution on reports (issue 19, item 9): stored
times stay UTC, every page, report and PDF shows them in HIPSTRESS_TIMEZONE with the
zone's abbreviation, reports and PDFs carry HIPSTRESS_INSTITUTION and _DEPARTMENT, and an
unknown zone is refused at start-up."""

from __future__ import annotations

import os
import re
import subprocess
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import pytest
from pydantic import ValidationError

from app.core.clock import day_start, fmt_time
from app.core.config import Settings
from tests.conftest import ADMIN_PASSWORD, HIP_A, HIPSTRESS, ROOT, running_server

BERLIN = ZoneInfo("Europe/Berlin")


def test_fmt_time_shows_the_zone_and_its_daylight_saving() -> None:
    winter = datetime(2026, 12, 22, 13, 5, tzinfo=UTC)
    summer = datetime(2026, 7, 1, 12, 0, 30, tzinfo=UTC)
    assert fmt_time(winter, zone=BERLIN) == "2026-12-22 14:05 CET"
    assert fmt_time(summer, zone=BERLIN, seconds=True) == "2026-07-01 14:00:30 CEST"
    assert fmt_time(winter, zone=BERLIN, time_only=True) == "14:05 CET"
    assert fmt_time(winter, zone=UTC) == "2026-12-22 13:05 UTC"
    assert fmt_time(None) == "–"
    assert fmt_time(datetime(2026, 12, 31, 23, 30, tzinfo=UTC), zone=BERLIN,
                    date_only=True) == "2027-01-01"  # the clinic's calendar day
    # a date filter means the clinic's calendar day
    assert day_start(date(2026, 12, 22), BERLIN) == datetime(2026, 12, 21, 23, 0, tzinfo=UTC)


def test_settings_validate_the_zone_and_tidy_the_names() -> None:
    s = Settings(timezone=" Europe/Ljubljana ", institution="  UMC \n Ljubljana ",
                 department="")
    assert s.timezone == "Europe/Ljubljana"
    assert s.institution == "UMC Ljubljana" and s.department is None
    assert Settings(timezone="").timezone is None  # unset: the server's zone
    with pytest.raises(ValidationError, match="HIPSTRESS_TIMEZONE: 'Mars/Olympus'"):
        Settings(timezone="Mars/Olympus")


def test_serve_refuses_an_unknown_zone(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update({"HIPSTRESS_TIMEZONE": "Mars/Olympus", "HIPSTRESS_DATA_DIR": str(tmp_path),
                "HIPSTRESS_DATABASE_URL": f"sqlite:///{tmp_path}/x.db",
                "PYTHONPATH": str(ROOT)})
    r = subprocess.run([HIPSTRESS, "serve", "--port", "1"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "HIPSTRESS_TIMEZONE: 'Mars/Olympus' is not a known time zone" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def clinic(tmp_path_factory: pytest.TempPathFactory) -> Any:
    env = {"HIPSTRESS_TIMEZONE": "Europe/Berlin",
           "HIPSTRESS_INSTITUTION": "University Medical Centre Ljubljana",
           "HIPSTRESS_DEPARTMENT": "Department of Orthopaedic Surgery"}
    with running_server("sqlite", tmp_path_factory.mktemp("clinic"), env) as server:
        yield server


def test_pages_reports_and_pdf_in_the_clinics_zone(clinic: Any) -> None:
    from tests.app.pdf_text import text_spans

    with clinic.api("admin") as c:
        p = c.post("/api/v1/patients", json={"identifier": "TZ-1", "side": "right"})
        a = c.post(f"/api/v1/patients/{p.json()['id']}/analyses", json=HIP_A)
        assert a.status_code == 201, a.text
        body = a.json()
    stored = datetime.fromisoformat(body["created_at"].replace("Z", "+00:00"))
    assert stored.utcoffset() is not None and stored.utcoffset().total_seconds() == 0
    local = fmt_time(stored, zone=BERLIN)  # e.g. "2026-12-22 04:06 CET"
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d CES?T", local)
    with clinic.browser_client("clin") as c:
        page = c.get(f"/analyses/{body['id']}").text
        assert local in page and " UTC" not in page
        assert local in c.get("/analyses").text
        report = c.get(f"/analyses/{body['id']}/report").text
        assert local in report
        assert "University Medical Centre Ljubljana" in report
        assert "Department of Orthopaedic Surgery" in report
        assert 'name="viewport"' in report  # the phone layout of the report
        pdf = c.get(f"/analyses/{body['id']}/report.pdf")
        assert pdf.status_code == 200
    text = " ".join(s.text for s in text_spans(pdf.content))
    assert "University Medical Centre Ljubljana" in text and local in text
    with clinic.browser_client("admin", password=ADMIN_PASSWORD) as c:
        audit = c.get("/admin/audit").text
        assert "From (Europe/Berlin)" in audit
        assert re.search(r"\d\d:\d\d:\d\d CES?T", audit)
