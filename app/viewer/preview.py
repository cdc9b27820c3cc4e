"""Static picture of the stress sphere from the 3D viewer's initial camera.

The result page shows it in the viewer's place while viser's client loads (issue 14):
the same scene (:class:`~app.viewer.scene.StressScene`, same colours) seen from the
same camera (:data:`~app.viewer.scene.CAMERA_POSITION`, ``CAMERA_LOOK_AT``, vertical
field of view ``CAMERA_FOV``), so that the sphere stays where it is when the live view
replaces the picture. The picture is square; the page centres it on the frame's height,
which is how a perspective camera with a vertical field of view places it on a wider
canvas.

Rays from the camera hit the unit sphere analytically; each hit takes the colour of the
scene's mesh there, blended from the nearest vertices (inverse distance), with a
little shading so it reads as a sphere. Pixels off the sphere are transparent.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.viewer.scene import CAMERA_FOV, CAMERA_LOOK_AT, CAMERA_POSITION, CAMERA_UP, StressScene

__all__ = ["preview_png", "preview_rgba"]


def preview_rgba(scene: StressScene, size: int = 640) -> NDArray[np.uint8]:
    """The sphere of ``scene`` as an RGBA image (size, size, 4) from the initial view.

    Parameters
    ----------
    scene : StressScene
        The scene the 3D viewer opens on (world frame, units of r).
    size : int, optional
        Width and height of the picture [px].
    """
    eye = np.asarray(CAMERA_POSITION, dtype=float)
    forward = np.asarray(CAMERA_LOOK_AT, dtype=float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(CAMERA_UP, dtype=float))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(CAMERA_FOV / 2)
    c = ((np.arange(size) + 0.5) / size * 2.0 - 1.0) * half

    def trace(rows: NDArray[Any], cols: NDArray[Any]) -> tuple[
            NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        sx, sy = np.meshgrid(c[cols], -c[rows])
        rays = forward + sx[..., None] * right + sy[..., None] * up
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        # |eye + t·ray| = 1: t = −b − √(b² − (|eye|² − 1)), b = eye·ray
        b = rays @ eye
        return rays, b, b * b - (eye @ eye - 1.0)

    # Only the sphere's bounding box is traced finely (it covers a fifth of the width).
    step = 8
    coarse = np.arange(0, size, step)
    _, _, d = trace(coarse, coarse)
    rr, cc = np.nonzero(d > 0)
    r0, r1 = max(coarse[rr.min()] - step, 0), min(coarse[rr.max()] + step + 1, size)
    c0, c1 = max(coarse[cc.min()] - step, 0), min(coarse[cc.max()] + step + 1, size)
    rays, b, disc = trace(np.arange(r0, r1), np.arange(c0, c1))
    hit = disc > 0
    t = -b[hit] - np.sqrt(disc[hit])
    points = eye + t[:, None] * rays[hit]

    rgb = _mesh_colours(scene, points)
    # Lambert-like shade towards the viewer: the picture reads as a ball, not a disc.
    facing = np.clip(-(points * rays[hit]).sum(axis=1), 0.0, 1.0)
    rgb *= (0.72 + 0.28 * facing)[:, None]

    out = np.zeros((size, size, 4), dtype=np.uint8)
    box = out[r0:r1, c0:c1]
    box[hit, :3] = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    box[hit, 3] = 255
    return out


def _mesh_colours(scene: StressScene, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """sRGB colours [0–255] of the scene's mesh at unit ``points`` (world frame).

    The mesh is :func:`~app.viewer.scene.sphere_mesh`'s grid: rings of constant angle θ
    from the acetabular axis (n + 1 on the loaded side, n + 1 on the other, the rim
    ring on both) × 4n meridians. The grid's axes are read back from its vertices, so a
    mirrored (left) hip needs nothing special; colours are interpolated bilinearly in
    (θ, φ) between the four vertices around each point.
    """
    v = np.asarray(scene.vertices, dtype=float)
    n = int(round((-8 + math.sqrt(64 + 32 * len(v))) / 16))
    seg = 4 * n
    grid = v.reshape(2 * (n + 1), seg, 3)
    colours = scene.vertex_colours[:, :3].astype(float).reshape(2 * (n + 1), seg, 3)
    e3 = grid[0, 0]  # the pole of the grid: the acetabular axis
    th1 = 0.5 * math.pi / n
    e1 = (grid[1, 0] - math.cos(th1) * e3) / math.sin(th1)
    e2 = (grid[1, n] - math.cos(th1) * e3) / math.sin(th1)  # meridian n: φ = 90°
    theta = np.arccos(np.clip(points @ e3, -1.0, 1.0))
    phi = np.arctan2(points @ e2, points @ e1) % (2 * math.pi)
    lower = theta > 0.5 * math.pi
    # fractional ring: 0 … n on the loaded side, n + 1 … 2n + 1 on the other
    ring = np.where(lower, n + 1 + (theta / (0.5 * math.pi) - 1.0) * n,
                    theta / (0.5 * math.pi) * n)
    r0 = np.floor(ring).astype(np.intp)
    r0 = np.where(lower, np.clip(r0, n + 1, 2 * n), np.clip(r0, 0, n - 1))
    fr = np.clip(ring - r0, 0.0, 1.0)[:, None]
    col = phi / (2 * math.pi) * seg
    c0 = np.floor(col).astype(np.intp) % seg
    c1 = (c0 + 1) % seg
    fc = (col - np.floor(col))[:, None]
    top = colours[r0, c0] * (1 - fc) + colours[r0, c1] * fc
    bottom = colours[r0 + 1, c0] * (1 - fc) + colours[r0 + 1, c1] * fc
    out: NDArray[np.float64] = top * (1 - fr) + bottom * fr
    return out


def preview_png(scene: StressScene, size: int = 640) -> bytes:
    """:func:`preview_rgba` as PNG bytes (fast compression: it is sent once, soon)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(preview_rgba(scene, size), "RGBA").save(buf, format="PNG",
                                                          compress_level=1)
    return buf.getvalue()
