"""Where on the articular sphere the peak contact stress p_max lies (docs/models.md §3, §4).

The cosine field ``p = p0 cos ν`` falls with the angle ν from the stress pole P, so the
peak is the loaded point nearest to the pole:

- the pole itself when it lies on the weight-bearing area (and, with a necrosis, outside
  the unloaded cap);
- with the pole inside the necrotic cap, the point of the cap border closest to the
  pole, where ``p_max = p0 cos(ϑ0 − angle(P, cap centre))`` (§4);
- with the pole beyond the acetabular rim, the point of the rim closest to the pole,
  ``p_max = p0 cos(Θ_a − π/2)`` (§3.1).

Figures and the 3D viewer mark p_max there, not at the pole.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Peak", "peak_location"]

Where = Literal["pole", "rim", "cap border"]


@dataclass(frozen=True)
class Peak:
    """Location of the peak contact stress.

    Attributes
    ----------
    point : ndarray, shape (3,)
        Unit vector to the peak (the frame of the arguments of :func:`peak_location`).
    where : {"pole", "rim", "cap border"}
        Which case of the model put it there.
    """

    point: NDArray[np.float64]
    where: Where


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v)


def _towards(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit tangent at ``a`` pointing along the great circle towards ``b``."""
    t = b - (b @ a) * a
    if np.linalg.norm(t) < 1e-12:  # b = ±a: every direction is as close; pick one
        helper = np.array([0.0, 1.0, 0.0]) if abs(a[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        t = helper - (helper @ a) * a
    return _unit(t)


def peak_location(
    pole: ArrayLike,
    axis: ArrayLike,
    *,
    cap_centre: ArrayLike | None = None,
    cap_radius: float = 0.0,
    pole_in_weight_bearing_area: bool | None = None,
    pole_in_cap: bool | None = None,
) -> Peak:
    """Point of the sphere where the contact stress is highest.

    Parameters
    ----------
    pole : array_like, shape (3,)
        Unit vector to the stress pole P.
    axis : array_like, shape (3,)
        Acetabular axis of symmetry (the rim is the great circle normal to it).
    cap_centre : array_like, shape (3,), optional
        Centre of the unloaded necrotic cap.
    cap_radius : float, optional
        Angular radius ϑ0 of that cap [rad].
    pole_in_weight_bearing_area, pole_in_cap : bool, optional
        The stored result's flags; computed from the geometry when not given (the stored
        flags win, so the figure says what the result table says).

    Returns
    -------
    Peak
    """
    p = _unit(np.asarray(pole, dtype=float))
    a = _unit(np.asarray(axis, dtype=float))
    in_wba = bool(p @ a >= 0.0) if pole_in_weight_bearing_area is None else bool(
        pole_in_weight_bearing_area)
    if cap_centre is not None and cap_radius > 0.0:
        c = _unit(np.asarray(cap_centre, dtype=float))
        in_cap = bool(p @ c > np.cos(cap_radius)) if pole_in_cap is None else bool(pole_in_cap)
        if in_cap:
            # the cap border point on the great circle from the cap centre through P
            border = np.cos(cap_radius) * c + np.sin(cap_radius) * _towards(c, p)
            return Peak(_unit(border), "cap border")
    if not in_wba:
        # the rim is the great circle normal to the axis: P projected onto its plane
        return Peak(_towards(a, p), "rim")
    return Peak(p, "pole")
