"""``hipstress analyse`` / ``hipstress stress``: the JSON contract, run as a user would."""

import json
import subprocess
import sys

import pytest

HIP_A = ["--l-mm", "199.1", "--c-mm", "60.9", "--h-mm", "143.1", "--z-mm", "60.6",
         "--x-mm", "17.4", "--r-mm", "22.5", "--ce-deg", "32"]
NECROSIS = ["--necrosis-theta-deg", "4", "--necrosis-phi-deg", "180", "--necrosis-size-deg", "28"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True,
                          text=True, timeout=60)


def test_analyse_hip_a_json_contract():
    p = run("analyse", *HIP_A, "--weight-kg", "70", *NECROSIS, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    f, s, n = out["force"], out["stress"], out["necrosis_stress"]
    # Daniel 2004 Tab. 5.5: R/W_B 2.78, ϑR 7.29°, Θ 16.62°, p_max/W_B 3595; necrosis 7814, 29.97°
    assert f["R_bw"] == pytest.approx(2.78, rel=0.01)
    assert abs(f["theta_R_deg"] - 7.29) < 0.1
    assert len(f["R_components_bw"]) == 3 and f["R_components_bw"][0] > 2.5
    assert abs(s["pole_theta_deg"] - 16.62) < 0.1
    assert s["pmax_bw"] == pytest.approx(3595, rel=0.005)
    assert s["pole_in_weight_bearing_area"] is True
    assert s["gradient_index_bw"] < 0 and 90 < s["functional_angle_deg"] < 120
    assert s["pmax_mpa"] == pytest.approx(s["pmax_bw"] * 70 * 9.81 / 1e6, rel=1e-9)
    assert s["gradient_index_mpa_per_m"] == pytest.approx(s["gradient_index_bw"] * 686.7 / 1e6)
    assert n["valid"] is True
    assert n["pmax_bw"] == pytest.approx(7814, rel=0.005)
    assert abs(n["pole_theta_deg"] - 29.97) < 0.1
    assert out["classification"]["overall"] == "at_risk"  # 2.46 MPa > 2 MPa
    assert out["model_version"].startswith("hipstress-models")


def test_stress_from_published_force():
    p = run("stress", "--force-bw", "2.78", "--theta-r-deg", "7.29", "--r-mm", "22.5",
            "--ce-deg", "32", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)["stress"]
    assert s["pmax_bw"] == pytest.approx(3595.6, rel=0.005)
    assert abs(s["pole_theta_deg"] - 16.66) < 0.1
    assert "pmax_mpa" not in s
    assert json.loads(p.stdout)["necrosis_stress"] is None


def test_human_summary():
    p = run("analyse", *HIP_A)
    assert p.returncode == 0
    assert "R/W_B = 2.77" in p.stdout and "p_max/W_B = 358" in p.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["analyse", *HIP_A[:-1], "95", "--json"], "ce_deg (centre-edge angle of Wiberg) must be "
         "between -30 and 70 deg; 95 deg was given"),
        (["analyse", *HIP_A, "--weight-kg", "700", "--json"], "weight_kg"),
        (["analyse", *HIP_A, "--necrosis-theta-deg", "4", "--json"], "give all three"),
        (["stress", "--force-bw", "0", "--theta-r-deg", "7", "--r-mm", "22", "--ce-deg", "30",
          "--json"], "force_bw"),
    ],
)
def test_bad_input_exit_2_with_message(args, needle):
    p = run(*args)
    assert p.returncode == 2
    assert needle in p.stderr
    assert json.loads(p.stdout)["error"]["kind"] == "invalid_input"


def test_outside_validity_exit_2():
    # A pelvis the reduction model cannot balance: no force, refused.
    p = run("analyse", "--l-mm", "250", "--c-mm", "56", "--h-mm", "186", "--z-mm", "25",
            "--x-mm", "55", "--r-mm", "22.5", "--ce-deg", "32", "--json")
    assert p.returncode == 2
    err = json.loads(p.stdout)["error"]
    assert err["kind"] == "outside_model_validity"
    assert err["field"] == "negative_group_tension"


def test_force_beyond_the_rim_is_an_incomplete_reading_exit_0():
    # ϑCE + ϑR < 0: the force points beyond the rim; no stress, still a reading (issue 19).
    p = run("stress", "--force-bw", "2.5", "--theta-r-deg", "5", "--r-mm", "25", "--ce-deg",
            "-20", "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["stress"]["valid"] is False and res["stress"]["pmax_bw"] is None
    assert res["stress"]["reason"] == "force_outside_acetabulum"
    assert "rim" in res["stress"]["message"]
    assert res["classification"]["complete"] is False


@pytest.mark.parametrize("ce_deg", ["-6.9999", "-3.7"])
def test_tiny_weight_bearing_area_gives_no_stress_with_the_value_and_the_limit(ce_deg):
    # ϑCE + ϑR = 1e-4° used to give p_max ≈ 1e-5 MPa (true: ~8e5 MPa) as a valid result;
    # ϑ_F below 10° is outside the stress model: no stress number, the reason instead.
    p = run("stress", "--force-bw", "2.5", "--theta-r-deg", "7", "--ce-deg", ce_deg,
            "--r-mm", "25", "--weight-kg", "70", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)["stress"]
    assert s["valid"] is False and s["reason"] == "weight_bearing_area_too_small"
    assert s["pmax_mpa"] is None and s["pmax_bw"] is None
    assert "ϑ_F = " in s["message"] and "at least 10°" in s["message"]


def test_small_area_just_above_the_limit_is_computed():
    # ϑCE + ϑR = 3.4°: ϑ_F = 10.19°, p_max = 23.125 MPa at 70 kg (50-digit oracle 23.1251).
    p = run("stress", "--force-bw", "2.5", "--theta-r-deg", "7", "--ce-deg", "-3.6",
            "--r-mm", "25", "--weight-kg", "70", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)["stress"]
    assert s["functional_angle_deg"] == pytest.approx(10.190434368, rel=1e-9)
    assert s["pmax_mpa"] == pytest.approx(23.1250738, rel=1e-7)


def test_necrosis_outside_validity_is_reported_in_json():
    p = run("analyse", *HIP_A, "--necrosis-theta-deg", "15", "--necrosis-phi-deg", "180",
            "--necrosis-size-deg", "28", "--json")
    assert p.returncode == 0
    n = json.loads(p.stdout)["necrosis_stress"]
    assert n["valid"] is False and n["reason"] == "cap_beyond_lateral_rim" and n["message"]


def test_non_numeric_argument_is_an_argparse_error():
    p = run("analyse", *HIP_A[:-1], "abc")
    assert p.returncode == 2 and "invalid float value" in p.stderr
