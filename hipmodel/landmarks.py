"""Radiograph parameters of the reduction model from 3-D landmarks (CT or motion capture).

The AP radiograph parameters (l, C, H, z, x of docs/models.md §2) are distances measured in
the frontal plane whose horizontal is the line through both femoral head centres. Given
the landmarks in any right-angled frame (e.g. the RAS frame of a CT), the same distances
are projections on the medio-lateral axis through the head centres and on the vertical
orthogonalised against it. This lets the reduction model be checked against patients with
instrumented implants (Bergmann et al. 2016).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["radiograph_parameters"]


def radiograph_parameters(
    hip_centre: ArrayLike,
    other_hip_centre: ArrayLike,
    iliac_lateral: ArrayLike,
    iliac_crest_top: ArrayLike,
    trochanter: ArrayLike,
    up: ArrayLike = (0.0, 0.0, 1.0),
) -> dict[str, float]:
    """Radiograph parameters of one hip from landmarks.

    Parameters
    ----------
    hip_centre, other_hip_centre : array_like, shape (3,)
        Centres of the femoral heads of the analysed and the other hip [m].
    iliac_lateral : array_like, shape (3,)
        Most lateral point of the iliac wing of the analysed side (iliac tubercle) [m].
    iliac_crest_top : array_like, shape (3,)
        Most superior point of the iliac crest of that side [m].
    trochanter : array_like, shape (3,)
        Effective muscle attachment point on the greater trochanter [m].
    up : array_like, shape (3,), optional
        Vertical (superior) direction of the frame.

    Returns
    -------
    dict
        ``l``, ``C``, ``H``, ``z`` (lateral positive), ``x`` (below the head centre
        positive) [m].

    Examples
    --------
    >>> p = radiograph_parameters([-0.08, 0, 0], [0.09, 0, 0], [-0.14, 0, 0.12],
    ...                           [-0.1, 0, 0.14], [-0.15, 0, -0.02])
    >>> {k: round(v, 3) for k, v in p.items()}
    {'l': 0.17, 'C': 0.06, 'H': 0.14, 'z': 0.07, 'x': 0.02}
    """
    hjc = np.asarray(hip_centre, dtype=float)
    lateral = hjc - np.asarray(other_hip_centre, dtype=float)
    l = float(np.linalg.norm(lateral))
    lateral /= l
    sup = np.asarray(up, dtype=float)
    sup = sup - (sup @ lateral) * lateral
    sup /= np.linalg.norm(sup)
    gt = np.asarray(trochanter, dtype=float) - hjc
    return {
        "l": l,
        "C": float((np.asarray(iliac_lateral, dtype=float) - hjc) @ lateral),
        "H": float((np.asarray(iliac_crest_top, dtype=float) - hjc) @ sup),
        "z": float(gt @ lateral),
        "x": float(-(gt @ sup)),
    }
