"""Frames, rotations and sphere grids shared by the models.

Model frame (docs/models.md §1): origin at the centre of the femoral head, x vertical
pointing down, y posterior, z horizontal in the frontal plane pointing medially.

Anatomical ("global") frame of the necrosis model (§4): Z up, X medial, Y anterior, so
that a direction has polar angle ϑ from the vertical and azimuth φ with φ = 0° medial,
90° anterior and 180° lateral. As a map of the model frame it is a reflection, which is
harmless: every quantity here (directions, integrals of vectors) is linear.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "rot_y",
    "model_to_anatomical",
    "anatomical_to_model",
    "unit_from_angles",
    "angles_from_unit",
    "acetabular_frame",
    "sphere_grid",
]

FloatArray = NDArray[np.float64]

# Rows: anatomical X (medial), Y (anterior), Z (up) expressed in the model frame.
_MODEL_TO_ANAT = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])


def rot_y(v: ArrayLike, phi: ArrayLike) -> FloatArray:
    """Rotate row vectors about the y axis, ``v · M(φ)`` (docs/models.md §1).

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Row vectors in the model frame [any unit].
    phi : array_like
        Rotation angle [rad], broadcast against ``v[..., 0]``.

    Returns
    -------
    ndarray, shape (..., 3)
        ``x' = x cos φ + z sin φ``, ``y' = y``, ``z' = −x sin φ + z cos φ``.

    Examples
    --------
    >>> rot_y([1.0, 0.0, 0.0], np.pi / 2).round(12)
    array([ 0.,  0., -1.])
    """
    v = np.asarray(v, dtype=float)
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(np.broadcast_arrays(x * c + z * s, y, -x * s + z * c), axis=-1)


def model_to_anatomical(v: ArrayLike) -> FloatArray:
    """Express model-frame vectors (x down, y posterior, z medial) in the anatomical
    frame (X medial, Y anterior, Z up)."""
    return np.asarray(v, dtype=float) @ _MODEL_TO_ANAT.T


def anatomical_to_model(v: ArrayLike) -> FloatArray:
    """Inverse of :func:`model_to_anatomical`."""
    return np.asarray(v, dtype=float) @ _MODEL_TO_ANAT


def unit_from_angles(theta: ArrayLike, phi: ArrayLike) -> FloatArray:
    """Unit vector from polar angle ``theta`` and azimuth ``phi`` [rad].

    Returns ``(sin θ cos φ, sin θ sin φ, cos θ)`` with shape ``(..., 3)``.
    """
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    st = np.sin(theta)
    return np.stack(np.broadcast_arrays(st * np.cos(phi), st * np.sin(phi), np.cos(theta)), -1)


def angles_from_unit(u: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Polar angle [rad, 0…π] and azimuth [rad, 0…2π) of vectors ``u`` (..., 3)."""
    u = np.asarray(u, dtype=float)
    norm = np.linalg.norm(u, axis=-1)
    theta = np.arccos(np.clip(u[..., 2] / norm, -1.0, 1.0))
    phi = np.mod(np.arctan2(u[..., 1], u[..., 0]), 2 * np.pi)
    return theta, phi


def acetabular_frame(theta_ce: ArrayLike) -> FloatArray:
    """Acetabular frame of a hip without anteversion, in model coordinates (§3.2).

    Parameters
    ----------
    theta_ce : array_like
        Centre-edge angle of Wiberg ϑCE [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rows ``e1, e2, e3``: ``e3 = a = (−sin ϑCE, 0, cos ϑCE)`` is the axis of symmetry
        (head centre → top of the shell), ``e1 = (−cos ϑCE, 0, −sin ϑCE)`` points to the
        lateral rim (azimuth 0), ``e2 = e3 × e1 = (0, −1, 0)`` anterior. Right-handed.
        A model-frame vector ``v`` has acetabular components ``frame @ v``.
    """
    t = np.asarray(theta_ce, dtype=float)
    c, s = np.cos(t), np.sin(t)
    zero, one = np.zeros_like(t), np.ones_like(t)
    e1 = np.stack([-c, zero, -s], -1)
    e2 = np.stack([zero, -one, zero], -1)
    e3 = np.stack([-s, zero, c], -1)
    return np.stack([e1, e2, e3], axis=-2)


def sphere_grid(
    n_theta: int, n_phi: int, theta_max: float = np.pi
) -> tuple[FloatArray, FloatArray]:
    """Midpoint grid on the unit sphere (cap ``0 ≤ ϑ ≤ theta_max`` about +Z).

    Parameters
    ----------
    n_theta, n_phi : int
        Number of cells in polar angle and azimuth.
    theta_max : float, optional
        Polar extent of the grid [rad]; π/2 gives a hemisphere whose rim is a cell edge.

    Returns
    -------
    points : ndarray, shape (n_theta * n_phi, 3)
        Unit vectors at the cell centres.
    weights : ndarray, shape (n_theta * n_phi,)
        Solid angle of each cell [sr] (exact cell areas, summing to the cap area).
    """
    edges = np.linspace(0.0, theta_max, n_theta + 1)
    theta = 0.5 * (edges[1:] + edges[:-1])
    band = np.cos(edges[:-1]) - np.cos(edges[1:])  # exact ∫ sin ϑ dϑ per band
    phi = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    points = unit_from_angles(tt, pp).reshape(-1, 3)
    weights = np.repeat(band * (2 * np.pi / n_phi), n_phi)
    return points, weights
