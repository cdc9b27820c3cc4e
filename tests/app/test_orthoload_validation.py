"""Reduction model against in-vivo hip forces of instrumented patients.

Data: Bergmann G. et al. 2016, PLoS ONE 11(5):e0155612 (orthoload.com), via the
HipJointForceModel project (mediTEC, RWTH Aachen; Fischer et al. 2021), EUPL-1.2.

The radiograph parameters come from the CT landmarks of each patient with the definitions
of docs/validation.md; the model force is compared with the measured peak force in
one-legged stance. Tests: the definitions follow the method (not the data), every shipped
subject has a finite prediction, the errors are what numpy computes from the rows, the
JSON contract of ``hipstress validate``, its exit codes, the page over a live server.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from app.cli import main
from app.core.resources import reference_dir
from app.figures.validation import scatter_svg
from app.importers.orthoload import (
    BASELINE,
    CHOSEN,
    TROCHANTER_TIP_REF_M,
    OrthoLoadError,
    radiograph_geometry,
    subjects,
)
from app.services.validation import definition_study, validate
from hipmodel.force import resultant_force
from hipmodel.muscles import REFERENCE_PELVIS_M
from tests.conftest import LiveServer

DATA = reference_dir("orthoload")  # package data, as the /validation page reads it
ROW_KEYS = {"name", "side", "l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "R_bw_predicted",
            "R_bw_measured", "error_pbw"}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", "validate", *args],
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def patients():
    return subjects(DATA)


@pytest.fixture(scope="module")
def report_json():
    proc = run("--landmarks", str(DATA), "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_landmark_geometry_is_physiological(patients):
    assert [p.name for p in patients] == ["H1L", "H2R", "H3L", "H4L", "H5L"]
    for p in patients:
        g = {k: v * 1e3 for k, v in p.radiograph_m.items()}
        assert 150 < g["l"] < 200 and 35 < g["C"] < 80 and 120 < g["H"] < 170
        # The effective attachment point lies lateral and distal to the trochanter tip.
        assert 45 < g["z"] < 85 and 12 < g["x"] < 35
        tip = p.geometry(CHOSEN.but(trochanter_z="landmark", trochanter_x="landmark"))
        assert g["z"] > tip["z"] * 1e3 and g["x"] > tip["x"] * 1e3


def test_trochanter_definition_is_the_models_own_scaling():
    # A femur that is the reference one scaled by k about the head centre has its tip
    # (piriformis insertion) at k·5.5 cm lateral: the effective point must come out at
    # k·(z_ref, x_ref), whatever the tip's small height.
    k = 1.1
    pelvis = {"HJC_L": np.array([-0.085, 0.0, 1.0]), "HJC_R": np.array([0.085, 0.0, 1.0]),
              "IT_L": np.array([-0.145, 0.0, 1.12]), "SIC_L": np.array([-0.11, 0.0, 1.14])}
    femur = {"HJC_L": pelvis["HJC_L"], "MEC_L": np.array([-0.06, 0.0, 0.58]),
             "LEC_L": np.array([-0.14, 0.0, 0.58]),
             "GT_L": pelvis["HJC_L"] + [-k * TROCHANTER_TIP_REF_M, 0.0, -0.001]}
    g = radiograph_geometry(pelvis, femur, "L")
    assert g["k"] == pytest.approx(k, rel=1e-2)  # mechanical axis slightly oblique
    assert g["z"] / g["x"] == pytest.approx(REFERENCE_PELVIS_M["z"] / REFERENCE_PELVIS_M["x"])
    assert g["l"] == pytest.approx(0.17) and g["C"] == pytest.approx(0.06)
    assert g["H"] == pytest.approx(0.14)
    base = radiograph_geometry(pelvis, femur, "L", BASELINE)
    assert base["z"] == pytest.approx(k * TROCHANTER_TIP_REF_M)
    assert base["x"] == pytest.approx(0.001)
    with pytest.raises(OrthoLoadError, match="SIC_L"):
        radiograph_geometry({k: v for k, v in pelvis.items() if k != "SIC_L"}, femur, "L")


def test_every_shipped_subject_has_a_finite_prediction(patients):
    report = validate(DATA)
    assert [r.name for r in report.rows] == [p.name for p in patients] and not report.skipped
    for r in report.rows:
        assert math.isfinite(r.predicted_bw) and 1.5 < r.predicted_bw < 4.0, r
        assert 2.0 < r.measured_bw < 3.5  # in-vivo peak of one-legged stance [W_B]
        g = {k: v * 1e-3 for k, v in r.geometry_mm.items()}
        direct = resultant_force(g["l"], g["C"], g["H"], g["z"], g["x"])
        assert r.predicted_bw == pytest.approx(float(direct.magnitude))
    # The reduction model is a 2-D simplification with generic muscles; hold it to a
    # mean bias within ±15 % and to beating the unscaled reference pelvis.
    ratios = np.array([r.predicted_bw / r.measured_bw for r in report.rows])
    assert abs(ratios.mean() - 1.0) < 0.15, ratios
    assert report.summary.mae_pbw < report.reference_summary.mae_pbw


def test_json_contract_and_errors_recomputed(report_json):
    out = report_json
    assert {"subjects", "mae_pbw", "rmse_pbw", "reference", "activity"} <= set(out)
    assert out["activity"] == "OLS" and "EUPL-1.2" in out["attribution"]
    for block in (out, out["reference"]):
        rows = block["subjects"]
        assert len(rows) == 5 and all(set(r) == ROW_KEYS for r in rows)
        e = np.array([r["R_bw_predicted"] - r["R_bw_measured"] for r in rows]) * 100
        assert [r["error_pbw"] for r in rows] == pytest.approx(e.tolist())
        assert block["mae_pbw"] == pytest.approx(float(np.mean(np.abs(e))))
        assert block["rmse_pbw"] == pytest.approx(float(np.sqrt(np.mean(e**2))))
    ref = out["reference"]["subjects"]
    assert [r["R_bw_predicted"] for r in ref] == pytest.approx([2.348] * 5, abs=5e-4)
    assert ref[0]["l_mm"] == pytest.approx(169.0)
    assert out["mae_pbw"] < out["reference"]["mae_pbw"]


def test_definition_table_starts_from_the_old_conversion():
    study = definition_study(DATA)
    labels = [d["label"] for d in study]
    assert labels[0].startswith("before") and labels[-1].startswith("unscaled reference")
    chosen = next(d for d in study if d["label"].startswith("chosen: all"))
    assert chosen["mae_pbw"] == pytest.approx(validate(DATA).summary.mae_pbw)
    # Before issue 10 the landmark conversion over-predicted most subjects (≈33 %BW).
    assert study[0]["bias_pbw"] > 0 and 25 < study[0]["mae_pbw"] < 40
    assert chosen["mae_pbw"] < study[0]["mae_pbw"]


def test_missing_or_unreadable_folder_exits_2(tmp_path, capsys):
    assert main(["validate", "--landmarks", str(tmp_path / "absent"), "--json"]) == 2
    err = json.loads(capsys.readouterr().out)["error"]
    assert err["field"] == "landmarks" and "not a directory" in err["message"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["validate", "--landmarks", str(empty)]) == 2
    assert "holds no" in capsys.readouterr().err
    broken = tmp_path / "broken"
    shutil.copytree(DATA, broken)
    (broken / "H3L_FemurLandmarks.fcsv").unlink()
    assert main(["validate", "--landmarks", str(broken), "--json"]) == 2
    assert "H3L_FemurLandmarks.fcsv" in json.loads(capsys.readouterr().out)["error"]["message"]
    (broken / "H3L_FemurLandmarks.fcsv").write_text("not,a,markup\n")
    assert main(["validate", "--landmarks", str(broken)]) == 2


def test_process_exit_code_on_a_missing_folder(tmp_path):
    proc = run("--landmarks", str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and "not a directory" in proc.stderr


def test_unknown_activity_exits_2(capsys):
    assert main(["validate", "--landmarks", str(DATA), "--activity", "XX", "--json"]) == 2
    assert json.loads(capsys.readouterr().out)["error"]["field"] == "activity"


def test_scatter_has_identity_line_and_axes_with_units():
    svg = scatter_svg(["A", "B"], [2.2, 2.6], [2.4, float("nan")], [2.35, 2.35])
    assert svg.startswith("<svg") and svg.count('class="subject"') == 1
    assert 'class="identity"' in svg and svg.count('class="reference"') == 2
    assert "measured |R| [% body weight]" in svg and "predicted |R| [% body weight]" in svg


def test_page_over_a_live_server(live_server: LiveServer, report_json) -> None:
    with live_server.browser_client("res") as c:
        # The muscle models are scored once in a worker; until then the page says so and
        # reloads itself.
        for _ in range(600):
            r = c.get("/validation")
            if 'id="validation-verdict"' in r.text:
                break
            assert 'id="validation-scoring"' in r.text and 'http-equiv="refresh"' in r.text
            time.sleep(1)
        bad = c.get("/validation", params={"activity": "nonsense"})
    assert r.status_code == 200, r.text
    assert bad.status_code == 422
    html = r.text
    assert 'href="/research"' in html  # the menu link to the research pages
    with live_server.browser_client("res") as c:
        assert 'href="/validation"' in c.get("/research").text
    assert '<figure class="chart" id="validation-chart"><svg' in html.replace("\n", "")
    assert 'class="identity"' in html and "[% body weight]" in html
    assert "EUPL-1.2" in html and "Bergmann" in html
    for row in report_json["subjects"]:
        m = re.search(rf'<tr data-subject="{row["name"]}">(.*?)</tr>', html, re.S)
        assert m, row["name"]
        cells = m.group(1)
        assert f'{row["R_bw_predicted"]:.3f}' in cells
        assert f'{row["R_bw_measured"]:.3f}' in cells
        assert f'{row["error_pbw"]:+.1f}' in cells
    summary = re.search(r'<tr data-row="landmarks">(.*?)</tr>', html, re.S)
    assert summary and f'{report_json["mae_pbw"]:.1f}' in summary.group(1)
    assert 'id="definition-table"' in html
    # every model beside the constant prediction, and the verdict in words
    for m in report_json["models"]:
        row = re.search(rf'<tr data-model="{re.escape(m["key"])}"[^>]*>(.*?)</tr>', html, re.S)
        assert row and f'{m["mae_pbw"]:.1f}' in row.group(1), m["key"]
    verdict = re.search(r'<p id="validation-verdict"><strong>(.*?)</strong>', html, re.S)
    assert verdict and "constant prediction" in verdict.group(1)


def test_every_model_and_the_baselines_recomputed(report_json):
    """n, MAE, bias and Pearson's r of every score follow from its own predictions; the
    leave-one-out constant is the mean of the other subjects."""
    out = report_json
    measured = {r["name"]: r["R_bw_measured"] for r in out["subjects"]}
    assert out["n"] == 5 and out["excluded"] == []
    models = {m["key"]: m for m in out["models"]}
    # the reduction model, both muscle models with every criterion, the baselines
    assert "reduction" in models and "baseline:constant_loo" in models
    assert sum(k.startswith("so9:") for k in models) == sum(
        k.startswith("so27:") for k in models) >= 20
    for m in out["models"]:
        names = list(m["predicted_bw"])
        assert m["n"] == len(names) == 5 - len(m["excluded"])
        y = np.array([measured[s] for s in names])
        yhat = np.array([m["predicted_bw"][s] for s in names])
        e = 100 * (yhat - y)
        assert m["mae_pbw"] == pytest.approx(float(np.mean(np.abs(e))))
        assert m["bias_pbw"] == pytest.approx(float(np.mean(e)), abs=1e-9)
        if m["correlation"]["r"] is not None:
            assert m["correlation"]["r"] == pytest.approx(float(np.corrcoef(yhat, y)[0, 1]))
    loo = models["baseline:constant_loo"]["predicted_bw"]
    for s in measured:
        others = [v for k, v in measured.items() if k != s]
        assert loo[s] == pytest.approx(sum(others) / 4)
    red = models["reduction"]
    assert red["mae_pbw"] == pytest.approx(out["mae_pbw"])
    assert out["correlation"] == red["correlation"]
    assert red["predicted_bw"] == {r["name"]: r["R_bw_predicted"] for r in out["subjects"]}
    assert out["baselines"]["constant_loo"] == models["baseline:constant_loo"]
    v = out["verdict"]
    assert v["reduction_mae_pbw"] == pytest.approx(red["mae_pbw"])
    assert v["best_mae_pbw"] == pytest.approx(min(m["mae_pbw"] for m in out["models"]
                                                  if m["kind"] == "model"))
    assert v["reduction_beats_constant"] == (red["mae_pbw"] < v["constant_mae_pbw"])
    assert f'{red["mae_pbw"]:.1f} %BW on 5 subjects' in v["text"]


def test_held_back_folder_scores_against_the_training_constant(tmp_path):
    """A folder the product has not seen: a subject without the activity is left out with
    its reason, n counts the rest, the shipped subjects' mean is the constant baseline."""
    held = tmp_path / "held"
    held.mkdir()
    for f in DATA.glob("H[245]*"):
        shutil.copy(f, held / f.name)
    (held / "H4L_OLS.xml").unlink()  # no one-legged stance for H4L
    proc = run("--landmarks", str(held), "--train", str(DATA), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["n"] == 2 and [s["name"] for s in out["subjects"]] == ["H2R", "H5L"]
    assert out["excluded"] == [{"name": "H4L", "reason": "no measurement of OLS"}]
    train = np.mean([np.linalg.norm(p.forces_bw["OLS"]) for p in subjects(DATA)])
    const = out["baselines"]["constant_train"]
    assert const["n"] == 2
    assert list(const["predicted_bw"].values()) == pytest.approx([float(train)] * 2)
    assert out["correlation"] == {"r": None, "p": None}  # undefined for n < 3
    assert out["verdict"]["constant_mae_pbw"] == pytest.approx(min(
        const["mae_pbw"], out["baselines"]["constant_loo"]["mae_pbw"]))
