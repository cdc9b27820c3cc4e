"""Static optimisation muscle models (hip-models.md §6) against the published rows of
Daniel 2004, Tab. 5.1 (quoted in hip-models.md §9) and their invariants."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from hipmodel import optimisation as opt
from hipmodel.muscles import REFERENCE_PELVIS_M
from hipmodel.optimisation import (
    CRITERIA,
    RESIDUAL_TOLERANCE,
    OptimisationError,
    PatientGeometry,
    criterion_value,
    equilibrium_problem,
    get_criterion,
    optimise,
    optimise_all,
)
from hipmodel.optimisation import lp as opt_lp
from hipmodel.optimisation import nonlinear as opt_nl
from hipmodel.validation import InputRangeError, ModelDomainError

# Daniel M (2004), Mathematical simulation of the hip joint loading, Tab. 5.1, as quoted
# in hip-models.md §9: model, criterion, R/W_B (x, y, z), |R|/W_B, synergism index S.
PUBLISHED_TAB_5_1 = [
    ("9", "F1", (2.24, 0.12, -0.27), 2.26, 0.77),
    ("9", "sigma2", (2.35, 0.09, -0.34), 2.38, 3.71),
    ("27", "F1", (2.49, 0.24, -0.28), 2.51, 0.89),
]

IDS = ["F1", "F2", "F3", "F4", "F5", "F6", "F7",
       "sigma1", "sigma2", "sigma3", "sigma4", "sigma5", "sigma6", "sigma7",
       "F_Fmax1", "F_Fmax2", "F_Mmax1", "F_Mmax2", "My_F_Mmax1", "My_F_Mmax2",
       "R_lin", "R_nonlin", "double_lp", "soft_saturation",
       "gto_lin", "gto_nonlin1", "gto_nonlin2"]


@pytest.fixture(scope="module")
def table():
    """Every criterion on both models, by (model, criterion)."""
    return {(r.model, r.criterion): r for r in optimise_all()}


@pytest.fixture(scope="module")
def problems():
    return {m: equilibrium_problem(m) for m in ("9", "27")}


@pytest.mark.parametrize(("model", "criterion", "R", "R_mag", "S"), PUBLISHED_TAB_5_1,
                         ids=[f"{m}-{c}" for m, c, *_ in PUBLISHED_TAB_5_1])
def test_published_rows(table, model, criterion, R, R_mag, S):
    res = table[(model, criterion)]
    assert_allclose(res.R_bw, R, atol=0.02)
    assert abs(res.R_bw_magnitude - R_mag) <= 0.02
    assert abs(res.synergism_index - S) <= 0.1


def test_registry_ids_exactly():
    assert list(CRITERIA) == IDS
    assert {c.kind for c in CRITERIA.values()} == {"linear", "nonlinear"}
    assert CRITERIA["soft_saturation"].sense == "max"


def test_unknown_criterion_lists_valid_ids():
    with pytest.raises(KeyError, match="valid: F1, F2.*gto_nonlin2"):
        get_criterion("F8")
    with pytest.raises(KeyError, match="sigma7"):
        optimise("9", "sigma")


def test_unknown_model():
    with pytest.raises(KeyError, match="valid: 27, 9"):
        optimise("12", "F1")


@pytest.mark.parametrize("model", ["9", "27"])
@pytest.mark.parametrize("criterion", IDS)
def test_every_result_balances_and_respects_bounds(table, problems, model, criterion):
    res = table[(model, criterion)]
    p = problems[model]
    F = res.forces
    assert res.status == "optimal"
    assert np.all(F >= 0.0) and np.all(F <= p.upper)
    # Recompute the equilibrium from the attachment points, independently of the solver.
    e = (p.femoral - p.pelvic) / np.linalg.norm(p.femoral - p.pelvic, axis=1)[:, None]
    moment = np.cross(p.pelvic, F[:, None] * e).sum(axis=0)
    l_ref = REFERENCE_PELVIS_M["l"]
    w_leg = 0.16 * 800.0
    a = (800.0 * 0.505 * l_ref - w_leg * 0.24 * l_ref) / (800.0 - w_leg)
    moment += np.cross([0.0, 0.0, a], [800.0 - w_leg, 0.0, 0.0])
    assert np.linalg.norm(moment) < RESIDUAL_TOLERANCE
    assert res.residual < RESIDUAL_TOLERANCE
    assert_allclose(res.R_bw * 800.0, (F[:, None] * e).sum(axis=0) + [800.0 - w_leg, 0, 0],
                    atol=1e-9)
    assert_allclose(res.stresses, F / p.muscles.pcsa)
    sigma = F / p.muscles.pcsa
    assert_allclose(res.synergism_index, sigma.sum() / sigma.max() - 1.0)
    assert 0.0 <= res.synergism_index <= p.n - 1
    assert res.objective == pytest.approx(criterion_value(criterion, p, F))
    assert res.solve_time > 0


@pytest.mark.parametrize("model", ["9", "27"])
@pytest.mark.parametrize("criterion", [c for c in IDS if c != "double_lp"])
def test_no_other_solution_beats_the_optimum(table, problems, model, criterion):
    # Every other criterion's optimum is a feasible force pattern too; none may give a
    # better value of this criterion than its own optimum (double_lp is lexicographic,
    # see its own test).
    sign = -1.0 if CRITERIA[criterion].sense == "max" else 1.0
    own = sign * table[(model, criterion)].objective
    tol = 1e-7 * max(1.0, abs(own))
    for other in IDS:
        value = sign * criterion_value(criterion, problems[model],
                                       table[(model, other)].forces)
        assert own <= value + tol, other


def test_double_lp_has_the_smallest_peak_stress(table):
    for model in ("9", "27"):
        peak = table[(model, "double_lp")].stresses.max()
        assert all(peak <= r.stresses.max() * (1 + 1e-7) for (m, _), r in table.items()
                   if m == model)


def test_r_lin_and_r_nonlin_minimise_the_hip_force(table):
    for model in ("9", "27"):
        lin = np.abs(table[(model, "R_lin")].R_bw).sum()
        mag = table[(model, "R_nonlin")].R_bw_magnitude
        for (m, _), r in table.items():
            if m == model:
                assert lin <= np.abs(r.R_bw).sum() + 1e-9
                assert mag <= r.R_bw_magnitude + 1e-9


def test_power_criteria_tend_to_equal_stress(table):
    # Crowninshield & Brand 1981: larger powers spread the load (S grows with n).
    s = [table[("27", f"sigma{n}")].synergism_index for n in range(1, 8)]
    assert all(b > a for a, b in zip(s, s[1:], strict=False))


def test_linear_criteria_are_global_and_single_start(table):
    for (_, c), r in table.items():
        if CRITERIA[c].kind == "linear":
            assert r.global_optimum and r.n_starts == 1 and r.method.startswith("highs")


@pytest.mark.parametrize("model", ["9", "27"])
@pytest.mark.parametrize("criterion", ["F2", "F7", "sigma4", "F_Mmax2", "R_nonlin",
                                       "soft_saturation"])
def test_interior_point_agrees_with_slsqp(table, problems, model, criterion):
    # Two independent routes to the same convex optimum: the interior point used by
    # optimise() and SLSQP from three starting points.
    res = table[(model, criterion)]
    assert res.method == "interior point" and res.global_optimum
    s = opt_lp._scaled(problems[model])
    sm = opt_nl._smooth(s, criterion)
    runs = [opt_nl._slsqp(sm, sm.from_u(u0), s.b) for u0 in opt_nl._starts(s, 3, 0)]
    best = min(criterion_value(criterion, problems[model],
                               problems[model].upper * opt_lp._polish(s, u))
               for u in runs if u is not None)
    sign = -1.0 if CRITERIA[criterion].sense == "max" else 1.0
    assert sign * res.objective <= sign * best + 1e-6 * abs(best)
    assert sign * res.objective >= sign * best - 1e-3 * abs(best)


@pytest.mark.parametrize("criterion", ["gto_nonlin1", "gto_nonlin2"])
def test_vertex_enumeration_proves_the_nine_muscle_optimum(table, problems, criterion):
    # Concave criteria on 9 muscles: the optimum is the best of every vertex; the
    # successive-LP local search alone may not beat it.
    res = table[("9", criterion)]
    assert res.global_optimum and "enumeration" in res.method
    s = opt_lp._scaled(problems["9"])
    levels = opt_nl._enumeration_levels(s, criterion)
    pts = opt_nl._basic_solutions(s, levels)
    assert len(pts) >= 10
    best = min(opt_nl._forces_objective(s, criterion, u) for u in pts)
    assert res.objective <= best + 1e-9 * abs(best)


def test_reference_geometry_equals_default():
    ref = optimise("27", "F1", geometry=PatientGeometry.reference())
    assert_allclose(ref.forces, optimise("27", "F1").forces, atol=1e-6)


def test_patient_scaling_moves_the_hip_force():
    # Hip A of Daniel 2004 Tab. 5.5: wider interhip distance, shorter trochanter lever
    # arm -> larger hip force than the reference pelvis, as in the reduction model.
    hip_a = PatientGeometry(0.1991, 0.0609, 0.1431, 0.0606, 0.0174)
    for model in ("9", "27"):
        res = optimise(model, "F1", geometry=hip_a)
        assert res.residual < RESIDUAL_TOLERANCE
        assert res.R_bw_magnitude > optimise(model, "F1").R_bw_magnitude


def test_patient_geometry_checked():
    with pytest.raises(InputRangeError, match="l_mm"):
        PatientGeometry(1.991, 0.0609, 0.1431, 0.0606, 0.0174)


def test_bad_body_weight():
    with pytest.raises(ValueError, match="body_weight"):
        equilibrium_problem("9", body_weight=-1.0)


@pytest.mark.parametrize("criterion", ["F1", "sigma2", "gto_nonlin1", "R_nonlin"])
def test_infeasible_equilibrium_is_an_error(criterion):
    # 20 kN of body weight cannot be balanced by muscles limited to 1 MPa.
    with pytest.raises(OptimisationError) as info:
        optimise("9", criterion, body_weight=20_000.0)
    assert isinstance(info.value, ModelDomainError)
    assert info.value.reason == "infeasible"
    assert info.value.criterion == criterion and info.value.model == "9"


def test_result_is_frozen(table):
    res = table[("9", "F1")]
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.criterion = "F2"  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.forces[0] = 1.0
    assert set(res.muscle_forces()) == set(res.muscle_names)


def test_criterion_values_by_hand(problems):
    p = problems["9"]
    F = np.linspace(10.0, 90.0, 9)
    assert criterion_value("F2", p, F) == pytest.approx(np.sum(F**2))
    assert criterion_value("sigma3", p, F) == pytest.approx(np.sum((F / p.muscles.pcsa) ** 3))
    N = p.gto_count
    q = np.maximum(0.0, F / N - 0.17)
    assert criterion_value("gto_nonlin1", p, F) == pytest.approx(
        np.sum(N * 40.0 * (0.3524 * q + 1 - np.exp(-q / 0.857))))
    assert criterion_value("gto_nonlin2", p, F) == pytest.approx(
        np.sum(N * 60.0 * np.log(F / (4.0 * N) + 1)))
    # N_GTO = 0.8 ρ_spindle ρ l0 A, in grams: gluteus medius anterior.
    l0 = np.linalg.norm(p.femoral[0] - p.pelvic[0])
    assert N[0] == pytest.approx(0.8 * 1.0 * 1040.0 * l0 * 26.6e-4 * 1e3)


@settings(max_examples=15, deadline=None)
@given(l_mm=st.floats(150, 220), c_mm=st.floats(45, 70), h_mm=st.floats(120, 160),
       z_mm=st.floats(50, 85), x_mm=st.floats(5, 35),
       criterion=st.sampled_from(["F1", "sigma2", "R_lin", "gto_lin", "F3"]))
def test_patient_geometries_balance(l_mm, c_mm, h_mm, z_mm, x_mm, criterion):
    geo = PatientGeometry(*(v * 1e-3 for v in (l_mm, c_mm, h_mm, z_mm, x_mm)))
    res = optimise("9", criterion, geometry=geo)
    assert res.residual < RESIDUAL_TOLERANCE
    assert 1.5 < res.R_bw_magnitude < 5.0
    # R points down and laterally, as the weight it carries.
    assert res.R_bw[0] > 0 and res.R_bw[2] < 0


@pytest.fixture(scope="module")
def hip_a_table():
    # Hip A of Daniel 2004 Tab. 5.5 with a heavier patient: every criterion must still
    # give a checked optimum on a scaled geometry.
    geo = PatientGeometry(0.1991, 0.0609, 0.1431, 0.0606, 0.0174)
    return {(r.model, r.criterion): r for r in optimise_all(geometry=geo, body_weight=1100.0)}


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("model", ["9", "27"])
@pytest.mark.parametrize("criterion", IDS)
def test_every_criterion_on_a_scaled_geometry(hip_a_table, model, criterion):
    res = hip_a_table[(model, criterion)]
    p = equilibrium_problem(model, geometry=PatientGeometry(0.1991, 0.0609, 0.1431, 0.0606,
                                                            0.0174), body_weight=1100.0)
    assert res.residual < RESIDUAL_TOLERANCE and res.body_weight == 1100.0
    assert np.all(res.forces >= 0) and np.all(res.forces <= p.upper)
    if CRITERIA[criterion].kind == "nonlinear" and criterion != "My_F_Mmax2":
        assert res.method != "slsqp"  # the interior point or SLP handled it


def test_every_unreproduced_published_row_has_a_reason(table):
    for key in opt.PUBLISHED_TABLE_5_1:
        cmp = opt.compare_published(table[key])
        assert cmp is not None
        assert (cmp.reason is None) is (cmp.reproduced and cmp.s_reproduced), key
        assert (cmp.reason is None) is (key not in opt.REASONS), key


def test_my_criteria_sign_follows_the_required_moment(problems):
    # hip-models.md §6: on 9 muscles every M_y has the sign of the required moment, so
    # My(F/Mmax) has only positive terms (identical to F/Mmax weighted by |M_y|); on 27
    # muscles the adductors get negative terms (their force is rewarded).
    p9, p27 = problems["9"], problems["27"]
    assert np.all(np.sign(p9.moment_arms[:, 1]) == np.sign(p9.required_moment[1]))
    r9 = optimise(p9, "My_F_Mmax1")
    assert_allclose(r9.R_bw, optimise(p9, "F_Mmax1").R_bw, atol=0.02)
    r27 = optimise(p27, "My_F_Mmax1")
    against = np.sign(p27.moment_arms[:, 1]) != np.sign(p27.required_moment[1])
    assert against.any() and np.any(r27.forces[against] > 0.5 * p27.upper[against])


def test_published_mmax_rows_follow_the_force_bound_reading(problems):
    # The documented reason for the F/Mmax rows: with M_max,i = σ_max A_i (r_i × e_i)
    # the published 9-muscle F/Mmax row (S = 0.27) and both (F/Mmax)^2 rows come out.
    for model, criterion, s_tol in (("9", "F_Mmax1", 0.02), ("9", "F_Mmax2", None),
                                    ("27", "F_Mmax2", None)):
        p = problems[model]
        q = dataclasses.replace(p, muscles=dataclasses.replace(p.muscles,
                                                               f_max=np.asarray(p.upper)))
        res = optimise(q, criterion)
        pub = opt.PUBLISHED_TABLE_5_1[(model, criterion)]
        assert_allclose([*res.R_bw, res.R_bw_magnitude], pub[:4], atol=0.015)
        if s_tol is not None:
            assert abs(res.synergism_index - pub[4]) <= s_tol
