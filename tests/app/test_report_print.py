"""The printed report: every text of the PDF, the figures' included, is at least 7 pt
at A4 as WeasyPrint lays it out (read back from the PDF with pypdf), and the figures of a
left hip say so. In-process on SQLite: the PDF a stored analysis gets from
:func:`app.services.reports.report_pdf`, as the report.pdf routes serve it."""

from __future__ import annotations

from typing import Any

import pytest

from app.core.db import Database
from app.schemas.inputs import HipInputs
from app.services import analyses, patients, reports, users
from app.web.render import make_templates
from tests.app.pdf_text import Span, text_spans
from tests.conftest import HIP_A, HIP_A_NECROSIS, ROOT

pytest.importorskip("weasyprint")

MIN_PT = 7.0


def _pdf(db: Database, values: dict[str, Any], side: str | None, mrn: str) -> list[Span]:
    env = make_templates(str(ROOT / "templates")).env
    with db.session() as s:
        user, _ = users.create_user(s, username=f"clin-{mrn.lower()}", role="clinician",
                                    password="figure-kestrel-29")
        p = patients.create_patient(s, patients.PatientData(identifier=mrn, side=side),
                                    user=user)
        a = analyses.create_analysis(s, HipInputs(**values), user=user, patient_id=p.id)
        pdf = reports.report_pdf(env, s, a, user, base_dir=ROOT)
    return text_spans(pdf)


@pytest.mark.parametrize("values, side", [
    (HIP_A_NECROSIS, "right"),
    (HIP_A_NECROSIS, "left"),
    (HIP_A, None),
], ids=["necrosis-right", "necrosis-left", "intact-side-unknown"])
def test_every_text_of_the_pdf_is_at_least_7_pt(sqlite_db: Database, values: dict[str, Any],
                                                 side: str | None) -> None:
    mrn = f"PRINT-{side}-{'nec' if 'necrosis' in values else 'int'}"
    spans = _pdf(sqlite_db, values, side, mrn)
    texts = [s.text for s in spans]
    # the figures' texts are among them: the frontal section's and both maps'
    for label in ("lateral", "medial", "superior", "posterior", "inferior", "anterior"):
        assert label in texts, label
    joined = " ".join(texts)
    assert "View from above" in joined and "View from the front" in joined
    note = {"right": "right hip, seen from the front", "left": "left hip, seen from the front",
            None: "right-hip convention (side not recorded)"}[side]
    assert joined.count(note) >= 3  # the section and both maps say which hip it is
    small = sorted((s for s in spans if s.size_pt < MIN_PT), key=lambda s: s.size_pt)
    assert not small, [(round(s.size_pt, 2), s.text, s.page) for s in small[:10]]
    # and the reading is not everything at one size (the sizes are really read)
    assert {round(s.size_pt) for s in spans} >= {7, 8, 9}
