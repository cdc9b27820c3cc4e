"""Reader of the OrthoLoad validation data, and the radiograph parameters of each subject.

Data: Bergmann G. et al. 2016, "Standardized Loads Acting in Hip Implants", PLoS ONE
11(5): e0155612 (Hip III data collection, orthoload.com), as prepared by the
HipJointForceModel project of mediTEC, RWTH Aachen University (Fischer et al. 2021,
J Biomech, doi:10.1016/j.jbiomech.2021.110526), licence EUPL v1.2.

Files per subject (H1L = subject 1, implant on the left ...): ``<S>_OLS.xml`` (one-legged
stance), ``<S>_LW.xml`` (level walking), ``<S>_SU.xml`` (standing up) with the mean peak
hip joint force in % body weight in the femur frame (+x lateral, +y anterior, +z up) and
the body weight; ``<S>_PelvisLandmarks.fcsv`` / ``<S>_FemurLandmarks.fcsv`` CT landmarks
(3D Slicer markups, RAS frame, mm).

Radiograph parameters from CT landmarks (docs/validation.md, with a figure). The method
(Iglič et al. 1993; docs/models.md §2) defines them on an AP radiograph whose horizontal is
the line through both femoral head centres:

* ``l``: distance between the head centres (``HJC_L``, ``HJC_R``);
* ``C``: horizontal distance from the head centre to the most lateral point of the iliac
  crest (``IT``, iliac tubercle);
* ``H``: vertical distance from the head centre to the top of the iliac crest (``SIC``);
* ``z``, ``x``: the *effective muscle attachment point* on the greater trochanter. The CT
  landmark ``GT`` is the tip of the trochanter, at the height of the head centre, where
  the piriformis inserts; the abductors insert lower and more laterally. The reduction
  model scales every trochanteric insertion, the piriformis one included, by one factor
  ``z/z_ref`` about the head centre, so the patient's factor is
  ``k = z_GT / |r'_9,z|`` (r'_9 = piriformis insertion of the reference, 5.5 cm lateral)
  and ``z = k z_ref``, ``x = k x_ref``. These coordinates are taken in the frame of the
  femur itself (vertical = mechanical axis, head centre to the middle of the
  epicondyles; frontal plane through the epicondylar axis), because the model places the
  femur in one-legged stance itself (§2 step 2); the leg's pose on the CT table must not
  enter.

:class:`Definitions` switches each of these choices back to the naive one, for the table
of docs/validation.md (what each definition changes).
"""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from hipmodel.muscles import MUSCLE_SETS, REFERENCE_PELVIS_M

__all__ = ["ATTRIBUTION", "BASELINE", "CHOSEN", "Definitions", "OrthoLoadError", "Subject",
           "frontal_points",
           "radiograph_geometry", "read_subject", "subjects"]

ATTRIBUTION = (
    "In-vivo data: Bergmann G. et al. 2016, PLoS ONE 11(5):e0155612 (orthoload.com), "
    "via the HipJointForceModel project (mediTEC, RWTH Aachen; Fischer et al. 2021), EUPL-1.2."
)

#: Lateral distance of the reference piriformis insertion r'_9 from the head centre: the
#: point of the reference femur that corresponds to the CT landmark GT (trochanter tip) [m].
TROCHANTER_TIP_REF_M = float(abs(MUSCLE_SETS["9"].femoral[8, 2]))


class OrthoLoadError(ValueError):
    """A validation folder or file is missing, unreadable or incomplete."""


@dataclass(frozen=True)
class Definitions:
    """How the CT landmarks become the radiograph parameters.

    Attributes
    ----------
    femur_frame : {"femoral", "ct"}
        Frame of the trochanter coordinates: the femur's own (mechanical axis vertical,
        epicondylar axis frontal) or the radiograph frame of the pelvis (the CT pose of
        the leg).
    trochanter_z : {"scaled", "landmark"}
        z of the effective attachment point: ``k z_ref`` with ``k = z_GT / 5.5 cm``, or the
        landmark GT itself.
    trochanter_x : {"scaled", "landmark"}
        x of that point: ``k x_ref``, or the height of the landmark GT.
    pelvis_frame : {"ct", "app"}
        Vertical of the pelvis for H: the CT (table) superior axis orthogonalised to the
        head-centre line, as on a supine AP radiograph, or the anterior pelvic plane
        (ASIS left and right, pubic symphysis).
    trochanter_rotation : {"anatomical", "frontal"}
        Femur in the anatomical position, or turned about its vertical axis until the
        trochanter lies in the frontal plane (z = its distance from the vertical axis).
    """

    femur_frame: Literal["femoral", "ct"] = "femoral"
    trochanter_z: Literal["scaled", "landmark"] = "scaled"
    trochanter_x: Literal["scaled", "landmark"] = "scaled"
    pelvis_frame: Literal["ct", "app"] = "ct"
    trochanter_rotation: Literal["anatomical", "frontal"] = "anatomical"

    def but(self, **changes: str) -> Definitions:
        """A copy with some choices changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


#: The definitions of this module (docs/validation.md).
CHOSEN = Definitions()
#: The conversion before issue 10: the landmark GT as the attachment point, CT frame.
BASELINE = Definitions("ct", "landmark", "landmark", "ct", "anatomical")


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
        ``l, C, H, z, x`` from the CT landmarks with :data:`CHOSEN` [m].
    pelvis, femur : dict
        The CT landmarks by label [m] (to recompute with other :class:`Definitions`).
    """

    name: str
    side: str
    body_weight_n: float
    forces_bw: dict[str, np.ndarray]
    radiograph_m: dict[str, float]
    pelvis: dict[str, np.ndarray]
    femur: dict[str, np.ndarray]

    def geometry(self, definitions: Definitions = CHOSEN) -> dict[str, float]:
        """``l, C, H, z, x`` [m] with other definitions."""
        return radiograph_geometry(self.pelvis, self.femur, self.side, definitions)


def _landmarks(path: Path) -> dict[str, np.ndarray]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise OrthoLoadError(f"cannot read {path}: {exc.strerror or exc}") from None
    lines = (line for line in text.splitlines() if line.strip() and not line.startswith("#"))
    out = {}
    try:
        for row in csv.reader(lines):
            out[row[11]] = np.array([float(v) for v in row[1:4]]) * 1e-3
    except (IndexError, ValueError):
        raise OrthoLoadError(f"{path.name}: not a 3D Slicer markup file") from None
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.linalg.norm(v), dtype=float)


def _need(points: dict[str, np.ndarray], label: str, where: str) -> np.ndarray:
    try:
        return points[label]
    except KeyError:
        raise OrthoLoadError(f"{where}: landmark {label} missing") from None


def radiograph_geometry(pelvis: dict[str, np.ndarray], femur: dict[str, np.ndarray],
                        side: str, definitions: Definitions = CHOSEN) -> dict[str, float]:
    """Radiograph parameters of one hip from its CT landmarks.

    Parameters
    ----------
    pelvis, femur : dict
        Landmarks by label in one CT frame (RAS, z superior) [m]: pelvis ``HJC_L``,
        ``HJC_R``, ``IT_<side>``, ``SIC_<side>`` (and ``ASIS_L``, ``ASIS_R``, ``PS`` or
        ``MP_<side>`` for ``pelvis_frame="app"``); femur ``HJC``, ``GT``, ``MEC``, ``LEC``
        of that side.
    side : {"L", "R"}
        The analysed hip.
    definitions : Definitions, optional
        Default :data:`CHOSEN`.

    Returns
    -------
    dict
        ``l``, ``C``, ``H``, ``z`` (lateral positive), ``x`` (below the head centre
        positive) [m], and ``k``, the trochanter scale factor z_GT / |r'_9,z| [1].

    Raises
    ------
    OrthoLoadError
        If a landmark is missing.

    Notes
    -----
    docs/models.md §2: the radiograph's horizontal is the line through both head centres;
    the reduction model scales the trochanteric points ``r'_x *= x/x_ref``,
    ``r'_z *= z/z_ref`` (Iglič et al. 1993), so the factor measured at the trochanter tip
    applies to the effective attachment point as well.
    """
    d = definitions
    other = "R" if side == "L" else "L"
    hjc = _need(pelvis, f"HJC_{side}", "pelvis")
    lateral = hjc - _need(pelvis, f"HJC_{other}", "pelvis")
    l_m = float(np.linalg.norm(lateral))
    lateral = lateral / l_m
    if d.pelvis_frame == "app":
        symphysis = pelvis.get("PS", pelvis.get(f"MP_{side}"))
        if symphysis is None:
            raise OrthoLoadError("pelvis: landmark PS (or MP) missing")
        asis_l, asis_r = _need(pelvis, "ASIS_L", "pelvis"), _need(pelvis, "ASIS_R", "pelvis")
        up = np.cross(np.cross(asis_r - asis_l, symphysis - asis_l), lateral)
        up = up if up[2] > 0 else -up
    else:
        up = np.array([0.0, 0.0, 1.0])
    up = _unit(up - (up @ lateral) * lateral)
    c_m = float((_need(pelvis, f"IT_{side}", "pelvis") - hjc) @ lateral)
    h_m = float((_need(pelvis, f"SIC_{side}", "pelvis") - hjc) @ up)

    f_hjc = _need(femur, f"HJC_{side}", "femur")
    gt = _need(femur, f"GT_{side}", "femur") - f_hjc
    if d.femur_frame == "femoral":
        lec, mec = _need(femur, f"LEC_{side}", "femur"), _need(femur, f"MEC_{side}", "femur")
        f_up = _unit(f_hjc - 0.5 * (lec + mec))
        epi = lec - mec  # medial to lateral epicondyle: lateral for either side
        f_lat = _unit(epi - (epi @ f_up) * f_up)
    else:
        f_up, f_lat = up, lateral
    if d.trochanter_rotation == "frontal":
        z_gt = float(np.linalg.norm(gt - (gt @ f_up) * f_up))
    else:
        z_gt = float(gt @ f_lat)
    x_gt = float(-(gt @ f_up))
    ref = REFERENCE_PELVIS_M
    k = z_gt / TROCHANTER_TIP_REF_M
    z_m = k * ref["z"] if d.trochanter_z == "scaled" else z_gt
    x_m = k * ref["x"] if d.trochanter_x == "scaled" else x_gt
    return {"l": l_m, "C": c_m, "H": h_m, "z": z_m, "x": x_m, "k": k}


def read_subject(folder: Path, name: str) -> Subject:
    """Read one subject (``name`` like ``H1L``) from ``folder``.

    Raises
    ------
    OrthoLoadError
        If a file is missing, unreadable or lacks a landmark.
    """
    side = name[-1]
    if side not in ("L", "R"):
        raise OrthoLoadError(f"{name}: the subject name must end in L or R (implant side)")
    pelvis = _landmarks(folder / f"{name}_PelvisLandmarks.fcsv")
    femur = _landmarks(folder / f"{name}_FemurLandmarks.fcsv")
    forces: dict[str, np.ndarray] = {}
    weight = float("nan")
    for f in sorted(folder.glob(f"{name}_*.xml")):
        try:
            root = ET.parse(f).getroot()
            weight = float(root.findtext("Weight_N", "nan"))
            values = [float(e.text or "nan") for e in root.findall("HJF_pBW")]
        except (OSError, ET.ParseError, ValueError) as exc:
            raise OrthoLoadError(f"{f.name}: unreadable ({exc})") from None
        if len(values) != 3:
            raise OrthoLoadError(f"{f.name}: expected three HJF_pBW values")
        forces[f.stem.split("_")[1]] = np.array(values) / 100.0
    geometry = radiograph_geometry(pelvis, femur, side)
    return Subject(name, side, weight, forces, geometry, pelvis, femur)


def subjects(folder: Path) -> list[Subject]:
    """All subjects with landmarks in ``folder``.

    Raises
    ------
    OrthoLoadError
        If ``folder`` is not a readable directory, holds no subject, or a subject's files
        are incomplete.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise OrthoLoadError(f"{folder} is not a directory")
    try:
        names = sorted(p.name.split("_")[0] for p in folder.glob("*_PelvisLandmarks.fcsv"))
    except OSError as exc:
        raise OrthoLoadError(f"cannot list {folder}: {exc.strerror or exc}") from None
    if not names:
        raise OrthoLoadError(f"{folder} holds no <S>_PelvisLandmarks.fcsv")
    return [read_subject(folder, n) for n in names]


def frontal_points(subject: Subject, definitions: Definitions = CHOSEN
                   ) -> dict[str, tuple[float, float]]:
    """Landmarks of one subject in the frontal plane, for the figure of docs/validation.md.

    Returns
    -------
    dict
        Label → (lateral, superior) relative to the head centre [mm]: ``HJC``,
        ``HJC other``, ``IT``, ``SIC`` in the radiograph frame; ``GT`` (landmark) and
        ``T`` (effective attachment point) as the model uses them.
    """
    g = subject.geometry(definitions)
    tip = subject.geometry(definitions.but(trochanter_z="landmark", trochanter_x="landmark"))
    side, other = subject.side, "R" if subject.side == "L" else "L"
    hjc = subject.pelvis[f"HJC_{side}"]
    lateral = hjc - subject.pelvis[f"HJC_{other}"]
    lateral = lateral / np.linalg.norm(lateral)
    up = np.array([0.0, 0.0, 1.0])
    up = _unit(up - (up @ lateral) * lateral)

    def at(label: str) -> tuple[float, float]:
        v = subject.pelvis[label] - hjc
        return float(v @ lateral * 1e3), float(v @ up * 1e3)

    return {"HJC": (0.0, 0.0), "HJC other": (-g["l"] * 1e3, 0.0), "IT": at(f"IT_{side}"),
            "SIC": at(f"SIC_{side}"), "GT": (tip["z"] * 1e3, -tip["x"] * 1e3),
            "T": (g["z"] * 1e3, -g["x"] * 1e3)}
