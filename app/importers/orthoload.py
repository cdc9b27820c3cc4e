"""Reader of the OrthoLoad subset shipped for validation.

Data: Bergmann G. et al. 2016, "Standardized Loads Acting in Hip Implants", PLoS ONE
11(5): e0155612 (Hip III data collection, orthoload.com), as prepared by the
HipJointForceModel project of mediTEC, RWTH Aachen University (Fischer et al. 2021,
J Biomech, doi:10.1016/j.jbiomech.2021.110526), licence EUPL v1.2.

Files per subject (H1L = subject 1, implant on the left ...): ``<S>_OLS.xml`` (one-legged
stance), ``<S>_LW.xml`` (level walking), ``<S>_SU.xml`` (standing up) with the mean peak
hip joint force in % body weight in the femur frame (+x lateral, +y anterior, +z up) and
the body weight; ``<S>_PelvisLandmarks.fcsv`` / ``<S>_FemurLandmarks.fcsv`` CT landmarks
(3D Slicer markups, RAS frame, mm).
"""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hipmodel.landmarks import radiograph_parameters

__all__ = ["ATTRIBUTION", "Subject", "read_subject", "subjects"]

ATTRIBUTION = (
    "In-vivo data: Bergmann G. et al. 2016, PLoS ONE 11(5):e0155612 (orthoload.com), "
    "via the HipJointForceModel project (mediTEC, RWTH Aachen; Fischer et al. 2021), EUPL-1.2."
)


@dataclass(frozen=True)
class Subject:
    """One instrumented patient.

    Attributes
    ----------
    name : str
        ``H1L`` ... (subject number and implant side).
    side : str
        ``"L"`` or ``"R"``.
    body_weight_n : float
        Body weight [N].
    forces_bw : dict
        Activity code (``OLS``, ``LW``, ``SU``) → hip force on the femoral head in the femur
        frame (+x lateral, +y anterior, +z up) [W_B].
    radiograph_m : dict
        ``l, C, H, z, x`` from the CT landmarks [m].
    """

    name: str
    side: str
    body_weight_n: float
    forces_bw: dict[str, np.ndarray]
    radiograph_m: dict[str, float]


def _landmarks(path: Path) -> dict[str, np.ndarray]:
    lines = (line for line in path.read_text().splitlines() if not line.startswith("#"))
    return {row[11]: np.array([float(v) for v in row[1:4]]) * 1e-3 for row in csv.reader(lines)}


def read_subject(folder: Path, name: str) -> Subject:
    """Read one subject (``name`` like ``H1L``) from ``folder``."""
    side = name[-1]
    other = "R" if side == "L" else "L"
    pelvis = _landmarks(folder / f"{name}_PelvisLandmarks.fcsv")
    femur = _landmarks(folder / f"{name}_FemurLandmarks.fcsv")
    forces: dict[str, np.ndarray] = {}
    weight = float("nan")
    for f in sorted(folder.glob(f"{name}_*.xml")):
        root = ET.parse(f).getroot()
        weight = float(root.findtext("Weight_N", "nan"))
        forces[f.stem.split("_")[1]] = np.array(
            [float(e.text or "nan") for e in root.findall("HJF_pBW")]) / 100.0
    geometry = radiograph_parameters(
        pelvis[f"HJC_{side}"], pelvis[f"HJC_{other}"], pelvis[f"IT_{side}"],
        pelvis[f"SIC_{side}"], femur[f"GT_{side}"],
    )
    return Subject(name, side, weight, forces, geometry)


def subjects(folder: Path) -> list[Subject]:
    """All subjects with landmarks in ``folder``."""
    names = sorted(p.name.split("_")[0] for p in folder.glob("*_PelvisLandmarks.fcsv"))
    return [read_subject(folder, n) for n in names]
