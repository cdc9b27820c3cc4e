"""Batch runs (issue 10): a generated study of a few hundred hips in two groups with
about 5 % bad rows of several kinds, through the service, the CLI and the web page.

Every good row must equal ``compute()`` / ``hipstress analyse --json`` for the same hip;
the bad rows, and only they, are errors naming the right field; the statistics equal
scipy.stats recomputed here from the output columns.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from app.schemas.inputs import HipInputs
from app.services import batch
from app.services.compute import compute
from app.services.readings import summary
from app.services.study_stats import study_statistics
from hipmodel.validation import PARAMETERS
from tests.conftest import HIPSTRESS, ROOT, csrf_from

COLUMNS = ["identifier", "group", "l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg",
           "weight_kg", "necrosis_theta_deg", "necrosis_phi_deg", "necrosis_size_deg",
           "harris"]
N_HIPS = 300
#: Bad rows by index: (column set to the value, the field the error must name).
BAD = {
    7: ("c_mm", "abc", "c_mm"),  # text in a number column
    23: ("r_mm", "5", "r_mm"),  # out of range
    41: ("h_mm", "", "h_mm"),  # missing required value
    77: ("z_mm", "20", "negative_group_tension"),  # with x 60, C 20 below
    96: ("weight_kg", "700", "weight_kg"),  # pounds for kilograms
    115: ("necrosis_theta_deg", "4", "necrosis_phi_deg"),  # necrosis incomplete
    133: ("x_mm", "1e400", "x_mm"),  # not finite
    150: ("l_mm", "19,91", "l_mm"),  # decimal comma, centimetres for millimetres
    171: ("ce_deg", "n/a", "ce_deg"),
    188: ("c_mm", "", "c_mm"),
    205: ("r_mm", "225", "r_mm"),
    239: ("z_mm", "40", "negative_group_tension"),
    256: ("l_mm", "600", "l_mm"),
}
NECROSIS = (12, 64, 180, 290)  # good rows with a necrotic cap (hip A's, Tab. 5.5)
#: Rows the contact-stress model cannot describe (the force beyond the rim): not errors
#: (issue 19), computed with an incomplete reading, no stress value, the reason noted.
BEYOND_RIM = {58: "-25", 222: "-29"}


def _hips() -> list[dict[str, Any]]:
    """Two groups: 220 normal (ϑCE ~ 32°) and 80 dysplastic (ϑCE ~ 12°) hips."""
    rng = np.random.default_rng(2004)
    rows = []
    for i in range(N_HIPS):
        dysplastic = i % 15 < 4
        hip = {
            "identifier": f"STUDY-{i:04d}",
            "group": "dysplastic" if dysplastic else "normal",
            "l_mm": f"{rng.normal(199, 9):.1f}", "c_mm": f"{rng.normal(61, 4):.1f}",
            "h_mm": f"{rng.normal(143, 7):.1f}", "z_mm": f"{rng.normal(61, 4):.1f}",
            "x_mm": f"{rng.normal(17, 3):.1f}", "r_mm": f"{rng.normal(24, 1.5):.1f}",
            "ce_deg": f"{rng.normal(12 if dysplastic else 32, 5):.1f}",
            "weight_kg": f"{rng.normal(72, 10):.1f}" if i % 2 else "",
            "necrosis_theta_deg": "", "necrosis_phi_deg": "", "necrosis_size_deg": "",
            "harris": str(int(rng.normal(72 if dysplastic else 91, 7))),
        }
        rows.append(hip)
    for i in NECROSIS:
        rows[i].update(ce_deg="32", necrosis_theta_deg="4", necrosis_phi_deg="180",
                       necrosis_size_deg="28")
    for i, value in BEYOND_RIM.items():
        rows[i]["ce_deg"] = value
    for i, (col, value, _field) in BAD.items():
        rows[i][col] = value
        if _field == "negative_group_tension":
            rows[i].update(x_mm="60", c_mm="20")
    return rows


def _csv(rows: list[dict[str, Any]]) -> bytes:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue().encode()


@pytest.fixture(scope="module")
def hips() -> list[dict[str, Any]]:
    return _hips()


@pytest.fixture(scope="module")
def study_csv(tmp_path_factory: pytest.TempPathFactory, hips: list[dict[str, Any]]) -> Path:
    path = tmp_path_factory.mktemp("batch") / "study.csv"
    path.write_bytes(_csv(hips))
    return path


@pytest.fixture(scope="module")
def run(study_csv: Path) -> batch.BatchRun:
    return batch.run_batch(batch.read_table(study_csv.read_bytes(), "study.csv"))


def _env() -> dict[str, str]:
    # the subprocess runs this checkout's code, whichever environment is installed
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    return env


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([HIPSTRESS, *args], capture_output=True, text=True,
                          env=env or _env(), timeout=600)


def _inputs(hip: dict[str, Any]) -> HipInputs:
    data: dict[str, Any] = {k: float(hip[k]) for k in batch.REQUIRED}
    if hip["weight_kg"]:
        data["weight_kg"] = float(hip["weight_kg"])
    if hip["necrosis_theta_deg"]:
        data["necrosis"] = {"theta_deg": float(hip["necrosis_theta_deg"]),
                            "phi_deg": float(hip["necrosis_phi_deg"]),
                            "size_deg": float(hip["necrosis_size_deg"])}
    return HipInputs(**data)


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-300)


# ------------------------------------------------------------------------- service


def test_bad_rows_and_only_they_are_errors(run: batch.BatchRun) -> None:
    assert len(run.rows) == N_HIPS
    assert [r.row for r in run.rows] == list(range(2, N_HIPS + 2))  # header is row 1
    errors = {i: r for i, r in enumerate(run.rows) if not r.ok}
    assert set(errors) == set(BAD)
    for i, (_col, _value, field) in BAD.items():
        r = errors[i]
        assert r.error_field == field, (i, r.error)
        assert all(v is None for v in r.values.values()) and r.reading is None
    # out of range: exactly the form's and the API's message
    assert errors[23].error == PARAMETERS["r_mm"].message(5.0)
    assert errors[96].error == PARAMETERS["weight_kg"].message(700.0)
    assert errors[150].error == PARAMETERS["l_mm"].message(19.91)
    assert "must be a number in mm" in errors[7].error and "'abc'" in errors[7].error
    assert "is required" in errors[41].error
    assert "finite" in errors[133].error
    for i in BEYOND_RIM:
        r = run.rows[i]
        assert r.ok and r.reading == "incomplete" and r.criteria["centre_edge_angle"] == \
            "dysplastic"
        assert r.criteria["peak_stress"] == "not_evaluated" and r.values["pmax_bw"] is None
        assert r.values["R_bw"] is not None and "cannot describe this hip" in r.note
    assert "reduction model's validity" in errors[77].error
    assert {m.split(" ")[0] for m in errors[115].error.split("; ")} == {
        "necrosis_phi_deg", "necrosis_size_deg"}


def test_every_good_row_equals_compute(run: batch.BatchRun,
                                       hips: list[dict[str, Any]]) -> None:
    n_checked = 0
    for i, r in enumerate(run.rows):
        if not r.ok:
            continue
        results = compute(_inputs(hips[i]))
        head = summary(results)
        for k in batch.RESULT_COLUMNS:
            assert _close(r.values[k], head.get(k)), (i, k, r.values[k], head.get(k))
        assert r.reading == results["classification"]["overall"]
        assert r.basis == results["classification"]["basis"]
        n_checked += 1
    assert n_checked == N_HIPS - len(BAD)
    assert {run.rows[i].basis for i in NECROSIS} == {"necrosis"}
    assert run.rows[0].extra == [hips[0]["harris"]]


def test_rows_equal_hipstress_analyse_json(run: batch.BatchRun,
                                           hips: list[dict[str, Any]]) -> None:
    for i in (0, 1, NECROSIS[0]):  # without and with a body mass, with a necrosis
        hip = hips[i]
        args = ["analyse", "--json"] + [a for k in batch.REQUIRED
                                        for a in (f"--{k.replace('_', '-')}", hip[k])]
        if hip["weight_kg"]:
            args += ["--weight-kg", hip["weight_kg"]]
        if hip["necrosis_theta_deg"]:
            args += ["--necrosis-theta-deg", "4", "--necrosis-phi-deg", "180",
                     "--necrosis-size-deg", "28"]
        p = _cli(*args)
        assert p.returncode == 0, p.stderr
        head = summary(json.loads(p.stdout))
        r = run.rows[i]
        for k in batch.RESULT_COLUMNS:
            assert _close(r.values[k], head.get(k)), (i, k)
        assert r.reading == head["reading"]


def test_unreadable_tables_raise() -> None:
    for data, words in [
        (b"", "empty"),
        (b"\x00\x01\x02binary", "neither CSV"),
        (b"a,b,c\n1,2,3\n", "no column l_mm"),
        (b"l_mm,c_mm,h_mm,z_mm,x_mm,r_mm,ce_deg\n", "no data rows"),
        (b"PK\x03\x04garbage", "XLSX"),
        (b"l_mm,l_mm,c_mm\n", "more than once"),
    ]:
        with pytest.raises(batch.BatchFileError, match=words):
            batch.read_table(data, "x.csv")


def test_statistics_equal_scipy(run: batch.BatchRun) -> None:
    st = study_statistics(run)
    assert (st["rows"], st["ok"], st["errors"]) == (N_HIPS, N_HIPS - len(BAD), len(BAD))
    g = {x["name"]: x for x in st["groupings"]}["group"]
    labels = [r.group if r.ok else None for r in run.rows]
    for grp in g["groups"]:
        x = np.array([r.values["pmax_bw"] for r, lab in zip(run.rows, labels, strict=True)
                      if lab == grp["label"] and r.values.get("pmax_bw") is not None])
        assert grp["pmax_bw"]["n"] == x.size
        assert grp["pmax_bw"]["mean"] == pytest.approx(x.mean(), rel=1e-12)
        assert grp["pmax_bw"]["sd"] == pytest.approx(x.std(ddof=1), rel=1e-12)
        assert grp["pmax_bw"]["median"] == pytest.approx(np.median(x), rel=1e-12)


# ------------------------------------------------------------------------- CLI


def _read_out_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _num(s: str) -> float | None:
    return float(s) if s not in ("", None) else None


def test_cli_csv_stats_plots(study_csv: Path, tmp_path: Path, run: batch.BatchRun) -> None:
    out, st_path, plots = tmp_path / "out.csv", tmp_path / "stats.json", tmp_path / "plots"
    p = _cli("batch", str(study_csv), "-o", str(out), "--stats", str(st_path),
             "--plots", str(plots), "--no-progress")
    assert p.returncode == 0, p.stderr
    assert f"{N_HIPS - len(BAD)} ok, {len(BAD)} with errors" in p.stderr
    rows = _read_out_csv(out)
    assert list(rows[0])[:6] == list(batch.HEAD_COLUMNS)
    assert list(rows[0])[-1] == "harris"
    assert [r["status"] == "error" for r in rows] == [i in BAD for i in range(N_HIPS)]
    for r, mine in zip(rows, run.rows, strict=True):  # full precision in the file
        for k in batch.RESULT_COLUMNS:
            assert _num(r[k]) == mine.values.get(k)
    # statistics recomputed with scipy from the output columns alone
    st = json.loads(st_path.read_text())
    every_ok = [r for r in rows if r["status"] == "ok"]
    # The stress statistics are of the hips that have a stress (not those beyond the rim).
    ok = [r for r in every_ok if r["functional_angle_deg"]]
    assert len(every_ok) - len(ok) == len(BEYOND_RIM)
    grp = {x["name"]: x for x in st["groupings"]}
    by_group = {lab: np.array([float(r["functional_angle_deg"]) for r in ok
                               if r["group"] == lab]) for lab in ("normal", "dysplastic")}
    t = stats.ttest_ind(by_group["dysplastic"], by_group["normal"], equal_var=True)
    (tt,) = [x for x in grp["group"]["t_tests"] if x["quantity"] == "functional_angle_deg"]
    assert tt["groups"] == ["dysplastic", "normal"]  # in order of first appearance
    assert tt["t"] == pytest.approx(t.statistic, rel=1e-10)
    assert tt["p"] == pytest.approx(t.pvalue, rel=1e-8)
    assert tt["df"] == by_group["normal"].size + by_group["dysplastic"].size - 2
    assert t.pvalue < 1e-6  # the two groups differ, as in the dissertation
    ce_all = np.array([float(r["ce_deg"]) for r in every_ok])
    harris = np.array([float(r["harris"]) for r in every_ok])
    dys = ce_all < 20.0
    ks = stats.ks_2samp(harris[~dys], harris[dys])
    ce = np.array([float(r["ce_deg"]) for r in ok])
    (kt,) = grp["centre_edge_angle"]["ks_tests"]
    assert set(kt["groups"]) == {"ϑCE < 20°", "ϑCE ≥ 20°"} and kt["column"] == "harris"
    assert kt["statistic"] == pytest.approx(ks.statistic, rel=1e-12)
    assert kt["p"] == pytest.approx(ks.pvalue, rel=1e-8)
    gp = np.array([float(r["gradient_index_bw"]) for r in ok if r["gradient_index_bw"]])
    gp_groups = {x["label"]: x["n"] for x in grp["stress_gradient"]["groups"]}
    assert gp_groups == {"G_p/W_B > 0": int((gp > 0).sum()),
                         "G_p/W_B ≤ 0": int((gp <= 0).sum())}
    fa = np.array([float(r["functional_angle_deg"]) for r in ok])
    corr = {c["quantity"]: c for c in st["correlations"]}["functional_angle_deg"]
    assert corr["pearson_r"] == pytest.approx(stats.pearsonr(ce, fa).statistic, rel=1e-10)
    coef = np.polynomial.polynomial.polyfit(ce, fa, 2)
    assert corr["fit"]["coefficients"] == pytest.approx(list(coef), rel=1e-8)
    resid = fa - np.polynomial.polynomial.polyval(ce, coef)
    r2 = 1 - np.sum(resid**2) / np.sum((fa - fa.mean()) ** 2)
    assert corr["fit"]["r_squared"] == pytest.approx(r2, rel=1e-10)
    assert corr["fit"]["r_squared"] > 0.8  # ϑ_F follows ϑCE closely
    pm = {c["quantity"]: c for c in st["correlations"]}["pmax_bw"]["fit"]
    lr = stats.linregress(ce, np.log([float(r["pmax_bw"]) for r in ok]))
    assert pm["model"] == "exponential"
    assert pm["coefficients"] == pytest.approx([math.exp(lr.intercept), lr.slope], rel=1e-9)
    # figures: SVG with real text and PDF, for each result against ϑCE
    for stem in ("pmax_bw_vs_ce", "gradient_index_bw_vs_ce", "functional_angle_deg_vs_ce",
                 "pmax_bw_histogram", "column_harris_histogram"):
        svg = (plots / f"{stem}.svg").read_text()
        assert "<text" in svg and ("centre-edge angle" in svg or "number of hips" in svg)
        assert (plots / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"


def test_cli_xlsx_in_and_out(hips: list[dict[str, Any]], tmp_path: Path,
                             run: batch.BatchRun) -> None:
    from openpyxl import Workbook, load_workbook

    wb = Workbook()
    ws = wb.active
    ws.append(COLUMNS)
    for hip in hips:  # numbers as numbers where they are numbers, text otherwise
        ws.append([(batch.parse_number(v) if k not in ("identifier", "group")
                    and batch.parse_number(v) is not None and "," not in v else (v or None))
                   for k, v in hip.items()])
    src = tmp_path / "study.xlsx"
    wb.save(src)
    out = tmp_path / "out.xlsx"
    p = _cli("batch", str(src), "-o", str(out), "--no-progress")
    assert p.returncode == 0, p.stderr
    sheet = load_workbook(out, read_only=True).worksheets[0]
    table = list(sheet.iter_rows(values_only=True))
    header, body = list(table[0]), table[1:]
    assert len(body) == N_HIPS
    col = {c: header.index(c) for c in header}
    for rec, mine in zip(body, run.rows, strict=True):
        assert rec[col["status"]] == mine.status
        assert rec[col["error_field"]] == mine.error_field
        for k in batch.RESULT_COLUMNS:
            assert rec[col[k]] == mine.values.get(k)  # numbers at full precision
        assert rec[col["reading"]] == mine.reading
    assert body[0][col["harris"]] == hips[0]["harris"] or \
        body[0][col["harris"]] == float(hips[0]["harris"])


@pytest.mark.parametrize("content", [b"\x00\x00garbage", b"name,score\nx,1\n", None])
def test_cli_unreadable_file_exits_2(tmp_path: Path, content: bytes | None) -> None:
    src = tmp_path / "in.csv"
    if content is not None:
        src.write_bytes(content)
    p = _cli("batch", str(src), "-o", str(tmp_path / "out.csv"), "--no-progress")
    assert p.returncode == 2
    assert "hipstress batch:" in p.stderr
    assert not (tmp_path / "out.csv").exists()


def test_cli_store_creates_patients_and_analyses(study_csv: Path, tmp_path: Path) -> None:
    from sqlalchemy import select

    from app.core.db import Database
    from app.models import Analysis, AuditEvent, Patient
    from app.services.users import create_user

    url = f"sqlite:///{tmp_path / 'store.db'}"
    db = Database(url)
    db.migrate()
    with db.session() as s:
        create_user(s, username="doc", role="clinician", password="a-long-password-1")
    env = {**_env(), "HIPSTRESS_DATABASE_URL": url, "HIPSTRESS_DATA_DIR": str(tmp_path)}
    short = tmp_path / "short.csv"
    short.write_text("\n".join(study_csv.read_text().splitlines()[:31]) + "\n")  # 30 hips
    p = _cli("batch", str(short), "-o", str(tmp_path / "out.csv"), "--store",
             "--no-progress", env=env)
    assert p.returncode == 2 and "--user" in p.stderr  # refuses to guess the account
    p = _cli("batch", str(short), "-o", str(tmp_path / "out.csv"), "--store", "--user",
             "doc", "--no-progress", env=env)
    assert p.returncode == 0, p.stderr
    rows = _read_out_csv(tmp_path / "out.csv")
    good = [r for r in rows if r["status"] == "ok"]
    assert len(good) == 28  # rows 7 and 23 are bad
    with db.session() as s:
        patients = {p.identifier: p.id for p in s.scalars(select(Patient))}
        assert set(patients) == {r["identifier"] for r in good}
        analyses = list(s.scalars(select(Analysis)))
        assert len(analyses) == 28
        for r in good:
            a = s.get(Analysis, int(r["analysis_id"]))
            assert a is not None and a.patient_id == patients[r["identifier"]]
            assert a.results["stress"]["pmax_bw"] == float(r["pmax_bw"]) or \
                a.inputs.get("necrosis")
        events = list(s.scalars(select(AuditEvent).where(AuditEvent.channel == "cli")))
        assert sum(e.action == "analysis.create" for e in events) == 28
        assert sum(e.action == "patient.create" for e in events) == 28
    # a rerun of the same file stores nothing again and reports the earlier ids
    p = _cli("batch", str(short), "-o", str(tmp_path / "out2.csv"), "--store", "--user",
             "doc", "--no-progress", env=env)
    assert p.returncode == 0, p.stderr
    assert "stored 0 analyses" in p.stderr and "28 rows were stored before" in p.stderr
    again = _read_out_csv(tmp_path / "out2.csv")
    assert [r["analysis_id"] for r in again] == [r["analysis_id"] for r in rows]
    with db.session() as s:
        assert len(list(s.scalars(select(Patient)))) == 28
        assert len(list(s.scalars(select(Analysis)))) == 28
    # another file (one more line) is another run: its rows are stored as new analyses
    longer = tmp_path / "longer.csv"
    longer.write_text("\n".join(study_csv.read_text().splitlines()[:32]) + "\n")
    p = _cli("batch", str(longer), "-o", str(tmp_path / "out3.csv"), "--store", "--user",
             "doc", "--no-progress", env=env)
    assert p.returncode == 0, p.stderr
    with db.session() as s:
        assert len(list(s.scalars(select(Patient)))) == 29
        assert len(list(s.scalars(select(Analysis)))) == 57
    db.dispose()


# ------------------------------------------------------------------------- web page


def _upload(c: Any, name: str, data: bytes, store: bool = False) -> Any:
    token = csrf_from(c.get("/batch").text)
    form = {"csrf_token": token}
    if store:
        form["store"] = "on"
    return c.post("/batch", data=form, files={"file": (name, data, "text/csv")},
                  timeout=300)


def test_web_upload_returns_table_stats_and_plots(live_server: Any,
                                                  study_csv: Path) -> None:
    with live_server.browser_client("res") as c:
        page = c.get("/batch")
        assert page.status_code == 200 and 'name="file"' in page.text
        r = _upload(c, "study.csv", study_csv.read_bytes())
        assert r.status_code == 200, r.text[:500]
        html = r.text
        assert f"{N_HIPS} rows, {N_HIPS - len(BAD)} ok, {len(BAD)} with errors" in html
        assert 'id="batch-table"' in html and "STUDY-0007" in html
        assert PARAMETERS["r_mm"].message(5.0) in html
        assert 'id="grouping-group"' in html and 'id="correlations"' in html
        assert html.count("<svg") >= 8 and "centre-edge angle" in html
        token = re.search(r'/batch/([A-Za-z0-9_-]+)/results\.csv', html)
        assert token
        got = c.get(f"/batch/{token.group(1)}/results.csv")
        assert got.status_code == 200
        rows = list(csv.DictReader(io.StringIO(got.text)))
        assert sum(x["status"] == "error" for x in rows) == len(BAD)
        st = c.get(f"/batch/{token.group(1)}/stats.json").json()
        assert st["errors"] == len(BAD)
        pdf = c.get(f"/batch/{token.group(1)}/plots/pmax_bw_vs_ce.pdf")
        assert pdf.content[:5] == b"%PDF-"
    with live_server.browser_client("clin") as other:  # a run is its author's only
        assert other.get(f"/batch/{token.group(1)}/results.csv").status_code == 404


def test_web_unreadable_upload_is_422(live_server: Any) -> None:
    with live_server.browser_client("clin") as c:
        r = _upload(c, "notes.csv", b"name;comment\nx;y\n")
        assert r.status_code == 422
        assert "no column l_mm" in r.text and 'id="batch-error"' in r.text


def test_web_store_creates_patients_visible_in_patient_pages(live_server: Any,
                                                             hips: list[dict[str, Any]]
                                                             ) -> None:
    few = [dict(h, identifier=f"WEB-{i}") for i, h in enumerate(hips[:10])]
    with live_server.browser_client("clin") as c:
        r = _upload(c, "few.csv", _csv(few), store=True)
        assert r.status_code == 200, r.text[:500]
        assert 'id="stored"' in r.text and "Stored 9 analyses" in r.text  # row 7 is bad
        assert "WEB-7</a>" not in c.get("/patients", params={"q": "WEB-7"}).text  # bad row
        found = c.get("/patients", params={"q": "WEB-3"})
        assert "WEB-3</a>" in found.text
        pid = re.search(r'href="/patients/(\d+)"[^>]*>\s*WEB-3', found.text)
        assert pid, found.text[:2000]
        page = c.get(f"/patients/{pid.group(1)}")
        aid = re.search(r'href="/analyses/(\d+)"', page.text)
        assert page.status_code == 200 and aid
        analysis = c.get(f"/analyses/{aid.group(1)}")
        assert analysis.status_code == 200
    # researchers store without patient data: analyses visible to them, no patients
    with live_server.browser_client("res") as c:
        r = _upload(c, "few.csv", _csv(few[:3]), store=True)
        assert "Stored 3 analyses without patient data" in r.text
        listed = c.get("/analyses").text
        ids = re.findall(r'href="/analyses/(\d+)"', r.text)
        assert len(ids) == 3 and all(f'/analyses/{i}"' in listed for i in ids)
    with live_server.api("admin") as api:
        for i in ids:
            assert api.get(f"/api/v1/analyses/{i}").json()["patient_id"] is None


def test_served_code_is_this_checkout(live_server: Any) -> None:
    # the live server must serve this checkout (PYTHONPATH), not an installed copy
    out = subprocess.run([sys.executable, "-c", "import app; print(app.__file__)"],
                         capture_output=True, text=True, env=_env(), check=True)
    assert Path(out.stdout.strip()).resolve().is_relative_to(ROOT.resolve())
    with live_server.browser_client("clin") as c:
        assert c.get("/batch").status_code == 200
