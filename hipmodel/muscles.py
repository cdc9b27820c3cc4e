"""Muscle datasets of the hip models, with provenance.

Attachment points are given in the model frame of the HIPSTRESS method (origin at the
centre of the femoral head, x vertical pointing down, y posterior, z medial) and
converted to SI on import. ``pelvic`` is the proximal point r, ``femoral`` the distal
point r'.

References
----------
.. [1] Iglič A, Srakar F, Antolič V (1993). Influence of the pelvic shape on the
   biomechanical status of the hip. Clin Biomech 8:223-224.
   doi:10.1016/0268-0033(93)90019-E
.. [2] Dostal WF, Andrews JG (1981). A three-dimensional biomechanical model of hip
   musculature. J Biomech 14:803-812. doi:10.1016/0021-9290(81)90036-8
.. [3] Delp SL, Loan JP (1995). A graphics-based software system to develop and analyze
   models of musculoskeletal structures. Comput Biol Med 25:21-34.
.. [4] Brand RA et al. (1986). Muscle fiber architecture in the human lower limb.
   J Biomech 19:589-596 (F_max).
.. [5] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague (27-muscle model, spindle densities after Stillman 2000).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MuscleSet",
    "MUSCLE_SETS",
    "get_muscle_set",
    "REFERENCE_PELVIS_M",
    "FEMUR_LENGTH_M",
]

#: Reference pelvis of the 9-muscle table [m]: interhip distance l, pelvic width C,
#: pelvic height H, trochanter coordinates z and x (Iglič et al. 1993).
REFERENCE_PELVIS_M = {"l": 0.169, "C": 0.0585, "H": 0.1352, "z": 0.071, "x": 0.0265}

#: Femur length x0 used to set the leg position in one-legged stance [m].
FEMUR_LENGTH_M = 0.423


@dataclass(frozen=True)
class MuscleSet:
    """A set of effective muscles.

    Attributes
    ----------
    name : str
        Identifier (``"9"`` or ``"27"``).
    names : tuple of str
        Muscle names.
    pelvic : ndarray, shape (n, 3)
        Pelvic (proximal) attachment points r_i [m].
    femoral : ndarray, shape (n, 3)
        Femoral (distal) attachment points r'_i [m].
    pcsa : ndarray, shape (n,)
        Physiological cross-sectional areas A_i [m²].
    f_max : ndarray, shape (n,)
        Maximal isometric forces after Brand [N].
    spindle_density : ndarray, shape (n,)
        Muscle-spindle density after Stillman [1/g].
    groups : tuple of str or None
        Group of each muscle for the reduction model (``"a"`` anterior, ``"b"`` middle,
        ``"g"`` posterior), None for a set without groups.
    source : str
        Provenance of the numbers.
    """

    name: str
    names: tuple[str, ...]
    pelvic: NDArray[np.float64]
    femoral: NDArray[np.float64]
    pcsa: NDArray[np.float64]
    f_max: NDArray[np.float64]
    spindle_density: NDArray[np.float64]
    groups: tuple[str, ...] | None
    source: str

    @property
    def n(self) -> int:
        """Number of muscles."""
        return len(self.names)


def _build(name, rows, source, grouped):
    cm = 0.01
    names = tuple(r[1] for r in rows)
    off = 1 if grouped else 0
    groups = tuple(r[2] for r in rows) if grouped else None
    pelvic = np.array([r[2 + off] for r in rows], dtype=float) * cm
    femoral = np.array([r[3 + off] for r in rows], dtype=float) * cm
    pcsa = np.array([r[4 + off] for r in rows], dtype=float) * cm**2
    f_max = np.array([r[5 + off] for r in rows], dtype=float)
    rho = np.array([r[6 + off] for r in rows], dtype=float)
    for arr in (pelvic, femoral, pcsa, f_max, rho):
        arr.setflags(write=False)
    return MuscleSet(name, names, pelvic, femoral, pcsa, f_max, rho, groups, source)


# index, name, group, r [cm], r' [cm], PCSA [cm²], F_max [N], spindle density [1/g]
_NINE = (
    (1, "gluteus medius anterior", "a", (-10.2, -2.7, -6.2), (2.6, 1.8, -7.3), 26.6, 546, 1.0),
    (2, "gluteus minimus anterior", "a", (-7.3, -2.9, -4.1), (2.7, -0.4, -6.9), 13.3, 180, 2.2),
    (3, "tensor fasciae latae", "a", (-7.8, -4.5, -5.6), (43.6, -2.2, -3.3), 12.0, 155, 1.0),
    (4, "rectus femoris", "a", (-3.7, -4.3, -2.6), (41.5, -4.3, -0.2), 40.0, 779, 0.9),
    (5, "gluteus medius middle", "b", (-13.2, 0.2, -1.8), (2.6, 1.8, -7.3), 26.6, 382, 1.0),
    (6, "gluteus minimus middle", "b", (-8.8, 0.4, -2.0), (2.7, -0.4, -6.9), 13.3, 190, 2.2),
    (7, "gluteus medius posterior", "g", (-9.7, 4.8, 1.5), (2.6, 1.8, -7.3), 26.6, 435, 1.0),
    (8, "gluteus minimus posterior", "g", (-7.1, 2.6, 0.0), (2.7, -0.4, -6.9), 13.3, 215, 2.2),
    (9, "piriformis", "g", (-5.5, 7.8, 4.7), (0.1, 0.1, -5.5), 10.0, 296, 3.5),
)

# index, name, r [cm], r' [cm], PCSA [cm²], F_max [N], spindle density [1/g]
_TWENTY_SEVEN = (
    (1, "adductor brevis", (3.49, -1.74, 5.17), (11.96, -0.09, -2.94), 6.39, 286, 1.3),
    (2, "adductor longus", (2.70, -4.45, 5.12), (21.11, -0.50, -2.34), 21.08, 418, 1.1),
    (3, "adductor magnus 1", (6.08, -0.29, 4.26), (12.11, 0.45, -3.39), 35.17, 346, 0.9),
    (4, "adductor magnus 2", (6.26, 0.70, 3.73), (22.85, -0.54, -2.27), 25.28, 312, 0.9),
    (5, "adductor magnus 3", (6.15, 0.10, 4.05), (38.37, -0.70, 2.66), 23.36, 444, 0.9),
    (6, "gemelli inferior et superior", (2.54, 3.72, -0.33), (0.33, 1.42, -4.43), 10, 109, 3.7),
    (7, "gluteus maximus 1", (-11.78, 4.34, -0.19), (5.66, 2.77, -4.70), 27.95, 382, 0.8),
    (8, "gluteus maximus 2", (-7.42, 5.88, 1.18), (10.16, 1.56, -4.19), 27, 546, 0.8),
    (9, "gluteus maximus 3", (-2.52, 7.95, 6.23), (14.19, 0.60, -4.11), 27.5, 368, 0.8),
    (10, "gluteus medius 1", (-8.70, -3.53, -5.28), (1.17, 2.18, -5.55), 35.51, 546, 1),
    (11, "gluteus medius 2", (-10.11, 0.94, -0.85), (0.58, 2.58, -5.27), 22.48, 382, 1),
    (12, "gluteus medius 3", (-6.71, 4.62, 0.33), (0.47, 3.09, -5.18), 29.41, 435, 1),
    (13, "gluteus minimus 1", (-4.86, -2.94, -3.75), (1.04, 0.72, -5.60), 10.2, 180, 2.2),
    (14, "gluteus minimus 2", (-5.01, -1.28, -3.10), (1.04, 0.96, -5.60), 12.5, 190, 2.2),
    (15, "gluteus minimus 3", (-5.03, 0.73, -1.75), (0.83, 1.35, -5.55), 18.42, 215, 2.2),
    (16, "iliacus", (-9.31, -0.87, -1.73), (6.21, 1.93, -1.29), 31.9, 429, 1.8),
    (17, "pectineus", (2.02, -3.30, 2.30), (8.22, 1.22, -2.53), 5.86, 177, 1.3),
    (18, "piriformis", (-5.69, 6.35, 4.46), (0.36, 1.48, -4.37), 35, 296, 3.5),
    (19, "psoas", (-14.53, -1.14, 3.92), (5.97, 1.88, -1.04), 29.9, 371, 1.8),
    (20, "quadratus femoris", (5.85, 3.82, 1.61), (3.59, 3.81, -3.66), 20.92, 254, 1.9),
    (21, "biceps femoris long head", (4.35, 4.83, 0.15), (46.02, -0.79, -4.56), 25.41, 717, 0.8),
    (22, "gracilis", (4.72, -1.98, 6.02), (47.09, -2.20, 1.95), 3.07, 108, 1.5),
    (23, "sartorius", (-5.53, -6.08, -5.61), (47.13, -4.03, 2.19), 6.36, 104, 1.2),
    (24, "semimembranosus", (4.49, 4.31, -0.14), (44.09, 0.83, 1.61), 52.75, 1030, 0.6),
    (25, "semitendinosus", (4.77, 4.76, 0.78), (48.29, -1.87, 1.60), 12.7, 328, 1.5),
    (26, "tensor fasciae latae", (-7.80, -4.50, -5.60), (43.60, -2.20, -3.30), 10.63, 155, 1),
    (27, "rectus femoris", (-2.55, -4.66, -2.87), (41.50, -4.30, -0.20), 35.14, 779, 0.9),
)

MUSCLE_SETS: dict[str, MuscleSet] = {
    "9": _build(
        "9",
        _NINE,
        "Iglič et al. 1993 after Dostal & Andrews 1981; F_max Brand 1986; spindles Stillman 2000",
        grouped=True,
    ),
    "27": _build(
        "27",
        _TWENTY_SEVEN,
        "Daniel 2004 after Delp & Loan 1995; PCSA Yamaguchi; F_max Brand 1986; "
        "spindles Stillman 2000",
        grouped=False,
    ),
}


def get_muscle_set(name: str | int) -> MuscleSet:
    """Look up a muscle set by name.

    Parameters
    ----------
    name : str or int
        ``"9"`` or ``"27"``.

    Returns
    -------
    MuscleSet

    Raises
    ------
    KeyError
        For an unknown name; the message lists the valid ones.

    Examples
    --------
    >>> get_muscle_set(9).n
    9
    """
    try:
        return MUSCLE_SETS[str(name)]
    except KeyError:
        raise KeyError(
            f"unknown muscle set {name!r}; valid: {', '.join(sorted(MUSCLE_SETS))}"
        ) from None
