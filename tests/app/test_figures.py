"""Figures of an analysis (app/figures.py): the frontal section SVG and the stress maps.

Reference case: hip A of Daniel 2004, Tab. 5.5 (hip-models.md §9), body mass 70 kg. The
expected numbers come from :func:`app.services.compute.compute`, never hard-coded, and
the colours of the maps are checked against the stress field itself.
"""

from __future__ import annotations

import io
import math
import re
import runpy
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from matplotlib import colormaps
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from app import figures
from app.schemas.inputs import ForceInputs, HipInputs
from app.services.compute import compute, compute_force
from hipmodel import ModelDomainError
from hipmodel.geometry import acetabular_frame, anatomical_to_model, unit_from_angles
from hipmodel.stress import stress_field

SVG = "{http://www.w3.org/2000/svg}"
HIP_A = {
    "l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
    "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0,
    "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0},
}


def _record(**changes: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    inputs = HipInputs(**{**HIP_A, **changes}).model_dump()
    return inputs, compute(HipInputs(**inputs))


@pytest.fixture(scope="module")
def hip_a() -> tuple[dict[str, Any], dict[str, Any]]:
    return _record()


@pytest.fixture(scope="module")
def hip_a_no_weight() -> tuple[dict[str, Any], dict[str, Any]]:
    return _record(weight_kg=None, necrosis=None)


def _by_class(root: ET.Element, cls: str) -> list[ET.Element]:
    return [e for e in root.iter() if cls in (e.get("class") or "").split()]


def _text_of(e: ET.Element) -> str:
    return "".join(e.itertext())


def _centre(root: ET.Element) -> tuple[float, float, float]:
    (circle,) = _by_class(root, "articular-circle")
    return float(circle.get("cx")), float(circle.get("cy")), float(circle.get("r"))


def _frontal_angle(cx: float, cy: float, x: float, y: float) -> float:
    """Angle from the upward vertical [deg], positive lateral (screen left)."""
    return math.degrees(math.atan2(cx - x, cy - y))


# ----------------------------------------------------------------- frontal section SVG


def test_section_is_an_embeddable_svg_element(hip_a):
    inputs, results = hip_a
    svg = figures.frontal_section_svg(inputs, results)
    assert svg.startswith("<svg ") and not svg.startswith("<?xml")
    root = ET.fromstring(svg)
    assert root.tag == f"{SVG}svg"
    assert root.get("role") == "img"
    assert re.fullmatch(r"0 0 \d+(\.\d+)? \d+(\.\d+)?", root.get("viewBox"))
    assert float(root.get("width")) > 0 and float(root.get("height")) > 0
    title = root.find(f"{SVG}title")
    assert title is not None and "Frontal section" in title.text
    assert f"{results['stress']['pmax_bw']:.0f}" in title.text
    assert root.get("aria-labelledby").split()[0] == title.get("id")
    for label in ("lateral", "medial", "superior"):
        assert any(_text_of(t) == label for t in root.iter(f"{SVG}text"))


def test_force_arrow_leans_laterally_at_theta_r(hip_a):
    inputs, results = hip_a
    root = ET.fromstring(figures.frontal_section_svg(inputs, results))
    cx, cy, _ = _centre(root)
    (arrow,) = _by_class(root, "force-arrow")
    path = arrow.find(f"{SVG}path")
    assert arrow.find(f"{SVG}polygon") is not None  # arrow head
    x0, y0, x1, y1 = map(float, re.findall(r"-?\d+(?:\.\d+)?", path.get("d")))
    assert (x0, y0) == pytest.approx((cx, cy))  # through the centre of the head
    assert y1 > cy and x1 < cx  # down and lateral (lateral is on the left)
    downward = math.degrees(math.atan2(cx - x1, y1 - cy))
    assert downward == pytest.approx(results["force"]["theta_R_deg"], abs=0.2)
    labels = [_text_of(e) for e in _by_class(root, "force-label")]
    assert labels == [f"R/WB = {results['force']['R_bw']:.2f}"]  # B a subscript tspan
    (label,) = _by_class(root, "force-label")
    sub = [t for t in label.iter(f"{SVG}tspan") if t.text == "B"]
    assert len(sub) == 1 and float(sub[0].get("dy")) > 0
    assert float(sub[0].get("font-size")) < float(label.get("font-size"))


def test_stress_pole_marker_sits_on_the_surface_at_theta(hip_a):
    inputs, results = hip_a
    root = ET.fromstring(figures.frontal_section_svg(inputs, results))
    cx, cy, r = _centre(root)
    (pole,) = _by_class(root, "stress-pole")
    marker = pole.find(f"{SVG}circle")
    x, y = float(marker.get("cx")), float(marker.get("cy"))
    assert math.hypot(x - cx, y - cy) == pytest.approx(r, abs=0.05)
    theta = results["stress"]["pole_theta_deg"]
    assert _frontal_angle(cx, cy, x, y) == pytest.approx(theta, abs=0.1)
    assert any(f"Θ = {theta:.1f}°" in _text_of(e) for e in _by_class(root, "pole-label"))


def test_peak_label_and_profile_match_the_result(hip_a):
    inputs, results = hip_a
    root = ET.fromstring(figures.frontal_section_svg(inputs, results))
    (peak,) = _by_class(root, "peak-label")
    text = _text_of(peak)
    assert f"{results['stress']['pmax_bw']:.0f} m⁻²" in text
    assert "3582" in text  # hip A, cf. 3595 m⁻² published (Daniel 2004, Tab. 5.5)
    assert f"{results['stress']['pmax_mpa']:.2f} MPa" in text
    # the deepest point of the radial profile is at the pole (intact hip, pole inside);
    # the profile is flat there (cos ν), so its argmin is known to about 2°, the marker
    # of p_max exactly
    cx, cy, r = _centre(root)
    (profile,) = _by_class(root, "stress-profile")
    pts = np.array([[float(c) for c in p.split(",")] for p in profile.get("points").split()])
    dist = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    k = int(np.argmin(dist))
    theta = results["stress"]["pole_theta_deg"]
    assert _frontal_angle(cx, cy, *pts[k]) == pytest.approx(theta, abs=2.0)
    (marker,) = _by_class(root, "peak-marker")
    mark = marker.find(f"{SVG}circle")
    mx, my = float(mark.get("cx")), float(mark.get("cy"))
    assert _frontal_angle(cx, cy, mx, my) == pytest.approx(theta, abs=0.1)
    assert math.hypot(mx - cx, my - cy) == pytest.approx(dist[k], abs=0.05)
    # depth ∝ p; by default one scale for the intact and the necrotic drawing of a record
    scale = max(results["stress"]["pmax_bw"], results["necrosis_stress"]["pmax_bw"])
    assert r - dist[k] == pytest.approx(0.52 * r * results["stress"]["pmax_bw"] / scale,
                                        rel=0.01)
    own = ET.fromstring(figures.frontal_section_svg(
        inputs, results, stress_scale_bw=results["stress"]["pmax_bw"]))
    (profile,) = _by_class(own, "stress-profile")
    pts2 = np.array([[float(c) for c in p.split(",")] for p in profile.get("points").split()])
    assert r - np.hypot(pts2[:, 0] - cx, pts2[:, 1] - cy).min() == pytest.approx(0.52 * r,
                                                                                 rel=0.01)
    # nothing loaded laterally of the rim (ϑCE) or 90° or more from the pole
    angles = np.array([_frontal_angle(cx, cy, *q) for q in pts])
    assert angles.max() <= inputs["ce_deg"] + 0.5
    assert angles.min() >= theta - 90.5


def test_necrosis_drawing_shows_the_cap_and_its_own_peak(hip_a):
    inputs, results = hip_a
    intact = figures.frontal_section_svg(inputs, results)
    nec_svg = figures.frontal_section_svg(inputs, results, with_necrosis=True)
    assert nec_svg != intact
    root = ET.fromstring(nec_svg)
    nec = results["necrosis_stress"]
    assert nec["valid"]
    (peak,) = _by_class(root, "peak-label")
    assert f"{nec['pmax_bw']:.0f} m⁻²" in _text_of(peak)
    assert 7700 < nec["pmax_bw"] < 7850  # 7814 published, 7808 by integration (§9)
    assert len(_by_class(root, "necrotic-cap")) == 1
    assert not _by_class(ET.fromstring(intact), "necrotic-cap")
    ids = {e.get("id") for e in root.iter() if e.get("id")}
    ids_intact = {e.get("id") for e in ET.fromstring(intact).iter() if e.get("id")}
    assert not ids & ids_intact  # both can sit in one HTML page
    # the stress is zero inside the cap: no profile point lies within its frontal trace
    cx, cy, _ = _centre(root)
    lo = -(inputs["necrosis"]["size_deg"] - inputs["necrosis"]["theta_deg"])
    hi = inputs["necrosis"]["theta_deg"] + inputs["necrosis"]["size_deg"]
    for profile in _by_class(root, "stress-profile"):
        for p in profile.get("points").split():
            x, y = map(float, p.split(","))
            if math.hypot(x - cx, y - cy) < 0.99 * _centre(root)[2]:
                assert not (lo + 0.5 < _frontal_angle(cx, cy, x, y) < hi - 0.5)


def test_invalid_necrosis_draws_the_intact_hip_with_a_note():
    # ϑN + ϑ0 = 50° > ϑCE = 32°: the cap reaches beyond the lateral rim (§4)
    inputs, results = _record(necrosis={"theta_deg": 20.0, "phi_deg": 180.0,
                                        "size_deg": 30.0})
    assert results["necrosis_stress"]["valid"] is False
    root = ET.fromstring(figures.frontal_section_svg(inputs, results, with_necrosis=True))
    (peak,) = _by_class(root, "peak-label")
    assert f"{results['stress']['pmax_bw']:.0f} m⁻²" in _text_of(peak)
    (note,) = _by_class(root, "note")
    assert "outside the model's validity" in " ".join(t.text for t in note)
    desc = root.find(f"{SVG}desc").text
    assert results["necrosis_stress"]["message"] in desc
    assert not _by_class(root, "necrotic-cap")


def test_section_without_weight_has_no_mpa(hip_a_no_weight):
    inputs, results = hip_a_no_weight
    svg = figures.frontal_section_svg(inputs, results, with_necrosis=True)
    root = ET.fromstring(svg)
    assert "MPa" not in svg
    assert "no necrosis" in _text_of(_by_class(root, "note")[0])


def test_section_renders_in_a_weasyprint_pdf(hip_a):
    weasyprint = pytest.importorskip("weasyprint")
    from pypdf import PdfReader

    inputs, results = hip_a
    html = ("<html><body><h1>Report</h1>"
            + figures.frontal_section_svg(inputs, results)
            + figures.frontal_section_svg(inputs, results, with_necrosis=True)
            + f'<img src="{figures.png_data_uri(figures.stress_map_png(inputs, results))}">'
            + "</body></html>")
    pdf = weasyprint.HTML(string=html, base_url=".").write_pdf()
    text = "".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf)).pages)
    assert f"{results['stress']['pmax_bw']:.0f}" in text
    assert f"{results['necrosis_stress']['pmax_bw']:.0f}" in text
    reader = PdfReader(io.BytesIO(pdf))
    assert any("/XObject" in (p.get("/Resources") or {}) for p in reader.pages)


# ------------------------------------------------------------------------ stress maps


def _render(inputs, results, **kw):
    fig = figures.stress_map_figure(inputs, results, **kw)
    img = imread(io.BytesIO(figures.figure_bytes(fig, "png")))[..., :3]
    return fig, img


def _pixel(fig, img, h: float, v: float) -> np.ndarray:
    x, y = fig.axes[0].transData.transform((h, v))
    return img[int(img.shape[0] - y), int(x)]


def _model_point(view: str, h: float, v: float) -> np.ndarray:
    d = math.sqrt(1 - h * h - v * v)
    return np.array([-d, v, h]) if view == "top" else np.array([-v, -d, h])


def test_stress_map_png_is_a_real_png(hip_a):
    inputs, results = hip_a
    png = figures.stress_map_png(inputs, results, dpi=100)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(io.BytesIO(png))
    # drawn at the size the report prints it: 58 mm wide
    assert img.shape[:2] == (round(figures.maps.HEIGHT_IN * 100), round(58 / 25.4 * 100))
    assert len(png) < 300_000
    fig, same = _render(inputs, results, dpi=100)
    np.testing.assert_array_equal(img[..., :3], same)


def test_top_view_pole_has_the_top_colour_and_unloaded_area_is_grey(hip_a):
    inputs, results = hip_a
    fig, img = _render(inputs, results, view="top")
    top = np.array(colormaps[figures.COLORMAP](1.0)[:3])
    grey = np.array(to_rgb(figures.ZERO_STRESS_COLOUR))
    pole = np.array(results["stress"]["pole_vector"])
    h, v, visible = figures.project_to_view(pole, "top")
    assert visible
    np.testing.assert_allclose(_pixel(fig, img, float(h), float(v)), top, atol=0.02)
    # laterally beyond the rim: the field is zero there (oracle: hipmodel.stress_field)
    axis = acetabular_frame(math.radians(inputs["ce_deg"]))[2]
    outside = _model_point("top", -0.85, 0.0)
    assert stress_field(outside[None], pole, results["stress"]["p0_bw"], axis)[0] == 0.0
    np.testing.assert_allclose(_pixel(fig, img, -0.85, 0.0), grey, atol=0.01)
    # a loaded point has the colour of its stress on the scale 0 … p_max
    for h, v in [(0.3, 0.3), (0.55, -0.2), (-0.2, 0.6)]:
        p = stress_field(_model_point("top", h, v)[None], pole, results["stress"]["p0_bw"],
                         axis)[0]
        assert p > 0
        expected = colormaps[figures.COLORMAP](p / results["stress"]["pmax_bw"])[:3]
        np.testing.assert_allclose(_pixel(fig, img, h, v), expected, atol=0.03)
    # the grey region is a real part of the picture, not a stray pixel
    grey_fraction = np.mean(np.all(np.abs(img - grey) < 0.01, axis=-1))
    assert grey_fraction > 0.03


def test_frontal_view_and_fixed_scale(hip_a_no_weight):
    inputs, results = hip_a_no_weight
    pole = np.array(results["stress"]["pole_vector"])
    axis = acetabular_frame(math.radians(inputs["ce_deg"]))[2]
    p0 = results["stress"]["p0_bw"]
    pmax = results["stress"]["pmax_bw"]
    h, v, visible = figures.project_to_view(pole, "frontal")
    assert visible  # the pole is in the frontal plane: on the outline of this view
    hh, vv = 0.8 * float(h), 0.8 * float(v)  # clear of the pole and peak markers
    p = stress_field(_model_point("frontal", hh, vv)[None], pole, p0, axis)[0]
    fig, img = _render(inputs, results, view="frontal")
    np.testing.assert_allclose(_pixel(fig, img, hh, vv),
                               colormaps[figures.COLORMAP](p / pmax)[:3], atol=0.03)
    # inferior half is not loaded
    np.testing.assert_allclose(_pixel(fig, img, 0.0, -0.6),
                               to_rgb(figures.ZERO_STRESS_COLOUR), atol=0.01)
    # colour bar in m⁻² without a weight; a fixed scale moves the pole colour down
    assert "[m⁻²]" in fig.axes[1].get_ylabel()
    fig2, img2 = _render(inputs, results, view="frontal", vmax=2 * pmax)
    np.testing.assert_allclose(_pixel(fig2, img2, hh, vv),
                               colormaps[figures.COLORMAP](p / (2 * pmax))[:3], atol=0.03)


def test_necrotic_cap_is_hatched_in_its_own_colour(hip_a):
    inputs, results = hip_a
    fig, img = _render(inputs, results, view="top", with_necrosis=True)
    n = inputs["necrosis"]
    centre = anatomical_to_model(unit_from_angles(math.radians(n["theta_deg"]),
                                                  math.radians(n["phi_deg"])))
    h, v, _ = figures.project_to_view(centre, "top")
    x, y = fig.axes[0].transData.transform((float(h), float(v)))
    row, col = int(img.shape[0] - y), int(x)
    window = img[row - 10:row + 10, col - 10:col + 10].reshape(-1, 3)
    cap = np.array(to_rgb(figures.CAP_COLOUR))
    is_cap = np.all(np.abs(window - cap) < 0.03, axis=-1)
    assert is_cap.mean() > 0.4  # the rest are the hatch lines
    assert (window.sum(axis=-1) < 0.6).mean() > 0.05
    # the colour scale tops at the necrotic peak, which appears on the map
    top = np.array(colormaps[figures.COLORMAP](1.0)[:3])
    assert np.any(np.all(np.abs(img - top) < 0.04, axis=-1))
    assert "5.34" in fig.texts[1].get_text()  # p_max = 7781 m⁻² × 686.7 N
    intact_fig, intact = _render(inputs, results, view="top")
    assert not np.array_equal(intact, img)


def test_stress_map_svg_and_bad_view(hip_a):
    inputs, results = hip_a
    svg = figures.stress_map_svg(inputs, results, view="frontal")
    assert ET.fromstring(svg.split("?>", 1)[-1].strip()).tag == f"{SVG}svg"
    with pytest.raises(ValueError, match="view must be 'top' or 'frontal'"):
        figures.stress_map_png(inputs, results, view="side")


def test_importing_figures_leaves_pyplot_alone():
    code = "import sys, app.figures; sys.exit('matplotlib.pyplot' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# -------------------------------------------------------------------------- sweeps


def test_ce_sweep_peak_falls_with_coverage():
    fig = figures.ce_sweep_figure()
    ax_p, ax_theta = fig.axes[:2]
    ce, pmax = ax_p.lines[0].get_data()
    ok = np.isfinite(pmax)
    assert not ok[0]  # ϑCE + ϑR ≤ 0: no solution, left out
    assert np.all(np.diff(np.asarray(pmax)[ok]) < 0)
    theta = np.asarray(ax_theta.lines[0].get_data()[1])
    assert np.all(np.diff(theta[ok]) < 0)  # the pole moves medially with more coverage


def test_gradient_sweep_changes_sign_where_the_pole_crosses_the_rim():
    fig = figures.gradient_sweep_figure()
    ce, gp = (np.asarray(a, dtype=float) for a in fig.axes[0].lines[0].get_data())
    theta = np.asarray(figures.ce_sweep_figure().axes[1].lines[0].get_data()[1])
    ok = np.isfinite(gp)
    assert np.all(np.sign(gp[ok]) == np.sign(theta[ok] - ce[ok]))
    assert gp[ok][0] > 0 > gp[ok][-1]


def test_docs_figures_build(tmp_path):
    script = runpy.run_path(str(Path(__file__).parents[2] / "docs" / "make_figures.py"),
                            run_name="make_figures")
    written = script["build"](tmp_path)
    names = {p.name for p, _, _ in written}
    assert {"ce_sweep.png", "gradient_sweep.svg", "hip_a_section.svg",
            "hip_a_section_necrosis.svg", "hip_a_top.png", "hip_a_top_necrosis.png"} <= names
    for path, size, _ in written:
        assert path.stat().st_size == size < 300_000
        if path.suffix == ".svg":
            ET.parse(path)
        else:
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_map_colours_are_the_3d_viewers():
    # paper and screen agree: same colour map, zero-stress grey and cap colour
    from app.viewer import scene

    assert figures.COLORMAP == scene.COLOUR_MAP
    assert np.allclose(np.array(to_rgb(figures.ZERO_STRESS_COLOUR)) * 255,
                       scene.ZERO_COLOUR[:3], atol=0.5)
    assert np.allclose(np.array(to_rgb(figures.CAP_COLOUR)) * 255, scene.CAP_COLOUR[:3],
                       atol=0.5)


def test_theta_r_arc_spans_from_the_vertical_to_r(hip_a):
    inputs, results = hip_a
    root = ET.fromstring(figures.frontal_section_svg(inputs, results))
    cx, cy, _ = _centre(root)
    (arc,) = _by_class(root, "force-angle")
    xy = np.array(re.findall(r"(-?\d+(?:\.\d+)?) (-?\d+(?:\.\d+)?)", arc.get("d")), dtype=float)
    down = np.degrees(np.arctan2(cx - xy[:, 0], xy[:, 1] - cy))  # from the downward vertical
    assert down[0] == pytest.approx(0.0, abs=0.1)
    assert down[-1] == pytest.approx(results["force"]["theta_R_deg"], abs=0.1)


# ------------------------------------------------------------- any valid record draws

_records = st.fixed_dictionaries({
    "force_bw": st.floats(0.5, 6.0),
    "theta_r_deg": st.floats(-20.0, 30.0),
    "r_mm": st.floats(15.0, 40.0),
    "ce_deg": st.floats(-30.0, 70.0),
    "weight_kg": st.one_of(st.none(), st.floats(20.0, 250.0)),
    "necrosis": st.one_of(st.none(), st.fixed_dictionaries({
        "theta_deg": st.floats(0.0, 90.0), "phi_deg": st.floats(0.0, 360.0),
        "size_deg": st.floats(1.0, 60.0)})),
})


def _force_record(raw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    inputs = ForceInputs(**raw).model_dump()
    try:
        results = compute_force(ForceInputs(**inputs))
    except ModelDomainError:
        assume(False)
        raise
    if results["stress"].get("valid", True) is False:
        # Beyond the stress model: no figure (the page says why), a clear refusal here.
        with pytest.raises(ValueError, match="no contact stress to draw"):
            figures.frontal_section_svg(inputs, results, with_necrosis=False)
        assume(False)
    return inputs, results


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_records)
def test_any_record_gives_a_well_formed_section(raw):
    inputs, results = _force_record(raw)
    for nec in (False, True):
        root = ET.fromstring(figures.frontal_section_svg(inputs, results, with_necrosis=nec))
        block = results["stress"]
        if nec and (results.get("necrosis_stress") or {}).get("valid"):
            block = results["necrosis_stress"]
        (peak,) = _by_class(root, "peak-label")
        assert f"{block['pmax_bw']:.0f} m⁻²" in _text_of(peak)
        assert len(_by_class(root, "stress-pole")) == 1
        # the profile never leaves the loaded arc: inside the head, outside its inner half
        cx, cy, r = _centre(root)
        for profile in _by_class(root, "stress-profile"):
            pts = np.array([[float(c) for c in p.split(",")]
                            for p in profile.get("points").split()])
            dist = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
            assert np.all(dist <= r + 0.1) and np.all(dist >= 0.48 * r - 0.1)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_records, st.sampled_from(["top", "frontal"]))
def test_any_record_gives_a_map(raw, view):
    inputs, results = _force_record(raw)
    png = figures.stress_map_png(inputs, results, view=view, with_necrosis=True, dpi=40)
    img = imread(io.BytesIO(png))
    assert img.shape[:2] == (round(figures.maps.HEIGHT_IN * 40), round(58 / 25.4 * 40))


def test_pole_on_the_far_side_is_said_not_drawn():
    # a posterior cap draws the necrotic pole posteriorly: hidden in the view from the front
    inputs, results = _record(necrosis={"theta_deg": 15.0, "phi_deg": 270.0, "size_deg": 20.0})
    nec = results["necrosis_stress"]
    assert nec["valid"] and nec["pole_vector"][1] > 0  # y posterior
    fig = figures.stress_map_figure(inputs, results, view="frontal", with_necrosis=True)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert any(t == "stress pole on the far side" for t in texts)
    assert len(fig.axes[0].lines) == 0  # neither the pole nor the peak (= pole) drawn
    fig_top = figures.stress_map_figure(inputs, results, view="top", with_necrosis=True)
    assert not any("far side" in t.get_text() for t in fig_top.axes[0].texts)
    assert len(fig_top.axes[0].lines) == 3  # pole ring and peak
    legend = [t.get_text() for t in fig_top.axes[0].get_legend().get_texts()]
    assert f"pole, Θ = {nec['pole_theta_deg']:.1f}°" in legend and "peak = pole" in legend


# ------------------------------------------------------- p_max where the peak is


def _closure_field(u: np.ndarray, block: dict[str, Any], axis: np.ndarray,
                   cap: np.ndarray | None, radius: float, tol: float = 1e-6) -> float:
    """p/W_B at ``u`` on the closed loaded area (its border counts as loaded: the peak
    of a pole in the cap lies on the cap border, where the strict field says 0)."""
    u = u / np.linalg.norm(u)
    if u @ axis < -tol or (cap is not None and u @ cap > math.cos(radius) + tol):
        return 0.0
    return float(block["p0_bw"]) * max(0.0, float(u @ np.asarray(block["pole_vector"])))


def _peak_case(kind: str) -> tuple[dict[str, Any], dict[str, Any], bool]:
    if kind == "intact":
        inputs, results = _record()
        return inputs, results, False
    if kind == "pole in cap":  # hip A's necrosis: the pole (Θ 29.9°) lies in the cap
        inputs, results = _record()
        assert results["necrosis_stress"]["pole_in_cap"]
        return inputs, results, True
    # ϑCE 10°: the pole lies beyond the lateral rim
    inputs, results = _record(ce_deg=10.0, necrosis=None)
    assert not results["stress"]["pole_in_weight_bearing_area"]
    return inputs, results, False


@pytest.mark.parametrize("kind", ["intact", "pole in cap", "pole beyond rim"])
def test_peak_marker_sits_where_the_field_is_highest(kind):
    inputs, results, nec = _peak_case(kind)
    block = results["necrosis_stress"] if nec else results["stress"]
    axis = np.asarray(acetabular_frame(math.radians(inputs["ce_deg"]))[2])
    cap, radius = None, 0.0
    if nec:
        n = inputs["necrosis"]
        cap = np.asarray(anatomical_to_model(unit_from_angles(
            math.radians(n["theta_deg"]), math.radians(n["phi_deg"]))))
        radius = math.radians(n["size_deg"])
    # the highest stress of the field over a fine grid of the sphere (the oracle)
    grid = np.random.default_rng(1).normal(size=(300_000, 3))
    grid /= np.linalg.norm(grid, axis=1)[:, None]
    field_max = stress_field(grid, block["pole_vector"], block["p0_bw"], axis,
                             cap_centre=cap, cap_radius=radius).max()
    assert field_max == pytest.approx(block["pmax_bw"], rel=2e-3)

    # stress map from above: the diamond, back-projected onto the sphere
    fig = figures.stress_map_figure(inputs, results, view="top", with_necrosis=nec)
    (marker,) = [ln for ln in fig.axes[0].lines if ln.get_gid() == "peak-marker"]
    h, v = (float(c[0]) for c in marker.get_data())
    p_marker = _closure_field(_model_point("top", h, v), block, axis, cap, radius, tol=1e-4)
    assert p_marker >= field_max * (1 - 1e-4)
    assert p_marker == pytest.approx(block["pmax_bw"], rel=1e-4)
    where = {"intact": "peak = pole", "pole in cap": "peak: cap border",
             "pole beyond rim": "peak: rim"}[kind]
    assert where in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]

    # frontal section: the marker at the frontal angle of that point, at the depth of p_max
    root = ET.fromstring(figures.frontal_section_svg(inputs, results, with_necrosis=nec))
    cx, cy, r = _centre(root)
    (mark,) = _by_class(root, "peak-marker")
    c = mark.find(f"{SVG}circle")
    alpha = math.radians(_frontal_angle(cx, cy, float(c.get("cx")), float(c.get("cy"))))
    u = np.array([-math.cos(alpha), 0.0, -math.sin(alpha)])  # all three peaks are frontal
    assert _closure_field(u, block, axis, cap, radius, tol=1e-3) >= field_max * (1 - 1e-3)
    if kind != "intact":  # the pole itself is unloaded: the marker is not on it
        pole_alpha = math.atan2(-block["pole_vector"][2], -block["pole_vector"][0])
        assert abs(alpha - pole_alpha) > math.radians(1.0)

    # 3D viewer: the p_max label is at the peak, and no vertex carries more
    from app.viewer.scene import SceneOptions, build_stress_scene
    from app.viewer.scene import model_to_world as to_world

    s = build_stress_scene(inputs, results, SceneOptions(
        resolution=120, state="necrosis" if nec else "intact"))
    world_axis, world_pole = to_world(axis), to_world(np.asarray(block["pole_vector"]))
    world_cap = None if cap is None else to_world(cap)
    p_peak = _closure_field(s.peak, {**block, "pole_vector": world_pole}, world_axis,
                            world_cap, radius)
    factor = s.p_max / block["pmax_bw"]
    assert p_peak * factor >= s.stress.max() * (1 - 1e-9)
    assert p_peak == pytest.approx(block["pmax_bw"], rel=1e-6)
    assert s.peak_where == where.removeprefix("peak: ").replace("peak = ", "")
    assert "pₘₐₓ" in s.pole_label
    assert ("stress pole:" in s.pole_label) == (kind == "intact")


# --------------------------------------------------------------- left and right hips


def _text_x(root: ET.Element, text: str) -> float:
    (t,) = [e for e in root.iter(f"{SVG}text") if _text_of(e) == text]
    return float(t.get("x"))


def test_left_hip_section_is_mirrored(hip_a):
    inputs, results = hip_a
    theta = results["stress"]["pole_theta_deg"]
    assert theta > 0  # a lateral pole
    for side, lateral_right in (("left", True), ("right", False), (None, False)):
        root = ET.fromstring(figures.frontal_section_svg(inputs, results, side=side))
        cx, cy, r = _centre(root)
        assert (_text_x(root, "lateral") > cx) == lateral_right
        assert (_text_x(root, "medial") < cx) == lateral_right
        (pole,) = _by_class(root, "stress-pole")
        px = float(pole.find(f"{SVG}circle").get("cx"))
        assert (px > cx) == lateral_right  # the lateral pole is drawn on the lateral side
        # the force leans laterally too
        (arrow,) = _by_class(root, "force-arrow")
        x1 = float(re.findall(r"-?\d+(?:\.\d+)?", arrow.find(f"{SVG}path").get("d"))[2])
        assert (x1 > cx) == lateral_right
        (note,) = _by_class(root, "side-note")
        expected = {"left": "left hip, seen from the front",
                    "right": "right hip, seen from the front",
                    None: "right-hip convention (side not recorded)"}[side]
        assert _text_of(note) == expected
    left = ET.fromstring(figures.frontal_section_svg(inputs, results, side="left"))
    right = ET.fromstring(figures.frontal_section_svg(inputs, results, side="right"))
    cx = _centre(left)[0]
    lp = float(_by_class(left, "stress-pole")[0].find(f"{SVG}circle").get("cx"))
    rp = float(_by_class(right, "stress-pole")[0].find(f"{SVG}circle").get("cx"))
    assert lp - cx == pytest.approx(cx - rp, abs=0.02)  # a mirror image
    with pytest.raises(ValueError, match="side"):
        figures.frontal_section_svg(inputs, results, side="both")


def test_left_hip_map_is_mirrored(hip_a):
    inputs, results = hip_a
    pole = np.array(results["stress"]["pole_vector"])
    grey = np.array(to_rgb(figures.ZERO_STRESS_COLOUR))
    fig, img = _render(inputs, results, view="top", side="left")
    h, v, visible = figures.project_to_view(pole, "top", side="left")
    assert visible and h > 0  # lateral pole on the right of the picture
    # beside the pole marker: the stress of the point behind that pixel
    hh, vv = float(h) + 0.2, float(v)  # clear of the markers
    u = _model_point("top", -hh, vv)  # mirrored: screen h = −z
    p = stress_field(u[None], pole, results["stress"]["p0_bw"],
                     acetabular_frame(math.radians(inputs["ce_deg"]))[2])[0]
    expected = colormaps[figures.COLORMAP](p / results["stress"]["pmax_bw"])[:3]
    np.testing.assert_allclose(_pixel(fig, img, hh, vv), expected, atol=0.03)
    # beyond the lateral rim, now on the right: unloaded
    np.testing.assert_allclose(_pixel(fig, img, 0.85, 0.0), grey, atol=0.01)
    right_fig, right = _render(inputs, results, view="top", side="right")
    np.testing.assert_allclose(_pixel(right_fig, right, -0.85, 0.0), grey, atol=0.01)
    assert not np.allclose(_pixel(fig, img, -0.3, 0.3), grey, atol=0.01)  # medial loaded
    labels = {t.get_text(): t.get_position()[0] for t in fig.axes[0].texts}
    assert labels["lateral"] > 0 > labels["medial"]
    assert "left hip, seen from the front" in [t.get_text() for t in fig.texts]
    unknown = figures.stress_map_figure(inputs, results, view="top")
    assert "right-hip convention (side not recorded)" in [t.get_text() for t in unknown.texts]


def test_optimisation_chart_typesets_the_criteria():
    from app.figures.charts import criterion_label
    from hipmodel.optimisation import CRITERIA

    assert criterion_label("sigma^2") == r"$\sigma^{2}$"
    assert criterion_label("(F/Fmax)^2") == r"$(F/F_\mathrm{max})^{2}$"
    assert criterion_label("GTO-lin") == "GTO-lin"  # a name: its hyphen is no minus
    labels = [c.label for c in CRITERIA.values()]
    n = len(labels)
    svg = figures.optimisation_svg(labels, [2.3] * n, np.full((n, 3), 0.5), ["a", "b", "c"])
    fig = figures.optimisation_figure(labels, [2.3] * n, np.full((n, 3), 0.5),
                                      ["a", "b", "c"])
    ticks = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert r"$\sigma^{2}$" in ticks and not any(t.startswith("sigma") for t in ticks)
    visible = re.sub(r"<!--.*?-->", "", svg, flags=re.S)  # matplotlib's source comments
    assert "σ" in visible and "sigma" not in visible  # text stays text in the SVG
    for ax in fig.axes[:2]:
        assert ax.get_xlabel()  # every axis says what it shows
    assert "[1]" in fig.axes[0].get_xlabel() and "[1]" in fig.axes[2].get_ylabel()
