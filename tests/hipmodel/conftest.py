import json
from pathlib import Path

import pytest

from app.core.resources import reference_dir

PUBLISHED = json.loads((Path(__file__).parents[1] / "data" / "published_cases.json").read_text())


def cases(kind: str) -> list:
    return [pytest.param(c, id=c["name"]) for c in PUBLISHED[kind]]


# the in-vivo data ship with the package (app/reference/orthoload)
ORTHOLOAD = reference_dir("orthoload")


@pytest.fixture(scope="session")
def orthoload() -> dict:
    """In-vivo hip joint forces (Bergmann et al. 2016, PLoS ONE 11(5):e0155612, via the
    HipJointForceModel project, EUPL-1.2) taken to the pelvic frame of §3.4 (x medial,
    y anterior, z superior) [W_B]: the femur frame of the files has x lateral, so x flips;
    the shaft tilt between femur and pelvis frames is neglected."""
    import xml.etree.ElementTree as ET

    out = {}
    for f in sorted(ORTHOLOAD.glob("*_*.xml")):
        vals = [float(e.text) for e in ET.parse(f).getroot().findall("HJF_pBW")]
        out[f.stem] = [-vals[0] / 100, vals[1] / 100, vals[2] / 100]
    assert len(out) >= 10
    return out
