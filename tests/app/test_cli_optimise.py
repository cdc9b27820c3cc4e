"""``hipstress optimise``: the JSON contract, the table of every criterion and the exit
codes, run as a real process."""

import json
import subprocess
import sys

import pytest

from app.cli import main
from hipmodel.optimisation import CRITERIA

KEYS = {"model", "criterion", "R_components_bw", "R_bw", "synergism_index",
        "muscle_forces_N", "residual"}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", "optimise", *args],
                          capture_output=True, text=True, timeout=120, check=False)


def test_published_row_through_the_process():
    # Daniel 2004 Tab. 5.1 via hip-models.md §9: 9 muscles, sigma^2.
    proc = run("--model", "9", "--criterion", "sigma2", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert KEYS <= set(out)
    assert out["model"] == "9" and out["criterion"] == "sigma2"
    assert out["R_components_bw"] == pytest.approx([2.35, 0.09, -0.34], abs=0.02)
    assert out["R_bw"] == pytest.approx(2.38, abs=0.02)
    assert out["synergism_index"] == pytest.approx(3.71, abs=0.1)
    assert len(out["muscle_forces_N"]) == 9
    assert all(f >= 0 for f in out["muscle_forces_N"].values())
    assert out["residual"] < 1e-6


def test_all_criteria_both_models_through_the_process():
    proc = run("--model", "all", "--all", "--json")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    assert isinstance(rows, list) and len(rows) == 2 * len(CRITERIA) == 54
    assert [(r["model"], r["criterion"]) for r in rows] == [
        (m, c) for m in ("9", "27") for c in CRITERIA]
    for r in rows:
        assert KEYS <= set(r)
        assert r["residual"] < 1e-6
        assert len(r["muscle_forces_N"]) == int(r["model"])
    row = next(r for r in rows if r["model"] == "27" and r["criterion"] == "F1")
    assert row["R_components_bw"] == pytest.approx([2.49, 0.24, -0.28], abs=0.02)
    assert row["R_bw"] == pytest.approx(2.51, abs=0.02)
    assert row["synergism_index"] == pytest.approx(0.89, abs=0.1)


def test_single_criterion_both_models_is_a_list(capsys):
    assert main(["optimise", "--model", "all", "--criterion", "F1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["model"] for r in rows] == ["9", "27"]


def test_human_summary(capsys):
    assert main(["optimise", "--model", "9", "--criterion", "F1"]) == 0
    out = capsys.readouterr().out
    assert "2.24" in out and "2.26" in out and "0.77" in out
    assert "gluteus medius anterior" in out and "N·m" in out


@pytest.mark.parametrize(("args", "field", "match"), [
    (["--model", "12", "--criterion", "F1"], "model", "unknown model '12'; valid: 9, 27, all"),
    (["--model", "9", "--criterion", "F8"], "criterion", "valid: F1, F2"),
    (["--model", "9"], "criterion", "either --criterion ID or --all"),
    (["--model", "9", "--criterion", "F1", "--all"], "criterion", "either"),
    (["--criterion", "F1", "--l-mm", "199"], "geometry", "all five"),
    (["--criterion", "F1", "--l-mm", "1991", "--c-mm", "60.9", "--h-mm", "143.1",
      "--z-mm", "60.6", "--x-mm", "17.4"], "l_mm", "between 100 and 300 mm"),
    (["--criterion", "F1", "--body-weight-n", "-5"], "body_weight_n", "positive"),
    (["--criterion", "sigma2", "--body-weight-n", "20000"], "sigma2", "cannot balance"),
])
def test_bad_input_exits_2(capsys, args, field, match):
    assert main(["optimise", *args, "--json"]) == 2
    captured = capsys.readouterr()
    assert match in captured.err
    err = json.loads(captured.out)["error"]
    assert err["field"] == field and match in err["message"]


def test_bad_criterion_exit_code_of_the_process():
    proc = run("--model", "27", "--criterion", "nope")
    assert proc.returncode == 2
    assert "unknown criterion 'nope'" in proc.stderr and "gto_nonlin2" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_patient_scaling_flags(capsys):
    args = ["--l-mm", "199.1", "--c-mm", "60.9", "--h-mm", "143.1", "--z-mm", "60.6",
            "--x-mm", "17.4"]
    assert main(["optimise", "--criterion", "F1", "--json", *args]) == 0
    scaled = json.loads(capsys.readouterr().out)
    assert main(["optimise", "--criterion", "F1", "--json"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert scaled["R_bw"] > ref["R_bw"]
    assert scaled["residual"] < 1e-6


# Row labels of tests/data/table_5_1.csv (a copy of the specification's whole published
# Tab. 5.1) → criterion ids of the registry.
_LABELS = {"F/Fmax": "F_Fmax1", "(F/Fmax)^2": "F_Fmax2", "F/Mmax": "F_Mmax1",
           "(F/Mmax)^2": "F_Mmax2", "My(F/Mmax)": "My_F_Mmax1", "My(F/Mmax)^2": "My_F_Mmax2",
           "double_LP": "double_lp", "GTO_lin": "gto_lin", "GTO_nonlin1": "gto_nonlin1",
           "GTO_nonlin2": "gto_nonlin2"}


def _published_table() -> dict[tuple[str, str], list[float]]:
    import csv
    from pathlib import Path

    path = Path(__file__).parents[1] / "data" / "table_5_1.csv"
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    rows = list(csv.DictReader(lines))
    out = {}
    for row in rows:
        cid = _LABELS.get(row["criterion"], row["criterion"].replace("^", ""))
        for m in ("9", "27"):
            out[(m, cid)] = [float(row[f"n{m}_{k}"]) for k in ("Rx", "Ry", "Rz", "R", "S")]
    return out


@pytest.fixture(scope="module")
def all_rows():
    proc = run("--model", "all", "--all", "--json")
    assert proc.returncode == 0, proc.stderr
    return {(r["model"], r["criterion"]): r for r in json.loads(proc.stdout)}


def test_every_published_row_is_shown_beside_ours(all_rows):
    table = _published_table()
    assert len(table) == 54
    reproduced = 0
    for key, pub in table.items():
        row = all_rows[key]
        shown = row["published"]
        assert shown["R_components_bw"] + [shown["R_bw"], shown["synergism_index"]] == pub
        ours = row["R_components_bw"] + [row["R_bw"]]
        ok = all(abs(a - b) <= 0.02 + 1e-9 for a, b in zip(ours, pub[:4], strict=True))
        assert shown["reproduced"] is ok, key
        assert shown["S_reproduced"] is (abs(row["synergism_index"] - pub[4]) <= 0.1 + 1e-9)
        assert shown["tolerance_R_bw"] == 0.02 and shown["tolerance_S"] == 0.1
        # A reason wherever either check fails, and none where both pass.
        assert (shown["reason"] is None) is (ok and shown["S_reproduced"]), key
        assert shown["reason"] is None or "not explained" not in shown["reason"], key
        reproduced += ok
    assert reproduced >= 38


@pytest.mark.parametrize("key", [("9", "F1"), ("9", "sigma2"), ("27", "F1")])
def test_specification_rows_are_reproduced(all_rows, key):
    # hip-models.md §9 quotes these three rows: R and S must agree.
    shown = all_rows[key]["published"]
    assert shown["reproduced"] and shown["S_reproduced"]


def test_patient_geometry_has_no_published_row(capsys):
    assert main(["optimise", "--model", "9", "--criterion", "F1", "--json", "--l-mm", "199.1",
                 "--c-mm", "60.9", "--h-mm", "143.1", "--z-mm", "60.6", "--x-mm", "17.4"]) == 0
    assert "published" not in json.loads(capsys.readouterr().out)
