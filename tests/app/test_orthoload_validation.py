"""Reduction model against in-vivo hip forces of instrumented patients.

Data: Bergmann G. et al. 2016, PLoS ONE 11(5):e0155612 (orthoload.com), via the
HipJointForceModel project (mediTEC, RWTH Aachen; Fischer et al. 2021), EUPL-1.2.

The radiograph parameters come from the CT landmarks of each patient (head centres, iliac
tubercle, top of the iliac crest, greater trochanter); the model force is compared with
the measured peak force in one-legged stance. The reduction model is a 2-D simplification
with generic muscles, so agreement within about ±30 % per patient is what it can promise;
we hold it to that, and to a mean bias within ±15 %.
"""

from pathlib import Path

import numpy as np
import pytest

from app.importers.orthoload import subjects
from hipmodel.force import resultant_force

DATA = Path(__file__).parents[1] / "data" / "orthoload"


@pytest.fixture(scope="module")
def patients():
    return subjects(DATA)


def test_landmark_geometry_is_physiological(patients):
    assert [p.name for p in patients] == ["H1L", "H2R", "H3L", "H4L", "H5L"]
    for p in patients:
        g = {k: v * 1e3 for k, v in p.radiograph_m.items()}
        assert 150 < g["l"] < 200 and 35 < g["C"] < 80 and 120 < g["H"] < 170
        assert 30 < g["z"] < 65 and -10 < g["x"] < 20


def test_reduction_model_matches_in_vivo_one_legged_stance(patients):
    ratios = []
    for p in patients:
        g = p.radiograph_m
        model = float(resultant_force(g["l"], g["C"], g["H"], g["z"], g["x"]).magnitude)
        measured = float(np.linalg.norm(p.forces_bw["OLS"]))
        assert 2.0 < measured < 3.5  # in-vivo peak of one-legged stance [W_B]
        ratios.append(model / measured)
    ratios = np.array(ratios)
    assert np.all((ratios > 0.7) & (ratios < 1.3)), ratios
    assert abs(ratios.mean() - 1.0) < 0.15, ratios.mean()
