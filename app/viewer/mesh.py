"""Geometry of the 3D stress scene: the sphere's triangulation, circles on it, glTF.

The articular sphere is meshed as two latitude–longitude hemispheres about the
acetabular axis (:func:`sphere_mesh`), so the acetabular rim is a ring of vertices and
the boundary of the weight-bearing area stays sharp. :func:`glb_bytes` writes one
coloured triangle mesh as binary glTF 2.0, the payload of viser's ``add_glb``.

Split out of :mod:`app.viewer.scene`, which re-exports the public names.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

__all__ = ["glb_bytes", "sphere_mesh"]

_RIM_EPS = 1e-9  # nudges the duplicated rim rings to their side of the rim [rad]


@lru_cache(maxsize=16)
def _local_sphere(
    n_rings: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Grid of :func:`sphere_mesh` in acetabular coordinates (axis = +z), cached."""
    n_phi = 4 * n_rings
    half = np.pi / 2
    theta_up = np.linspace(0.0, half - _RIM_EPS, n_rings + 1)
    theta_low = np.linspace(half + _RIM_EPS, np.pi, n_rings + 1)
    theta = np.concatenate([theta_up, theta_low])
    phi = np.arange(n_phi) * (2 * np.pi / n_phi)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    grid3 = np.empty((len(theta), n_phi, 3))
    grid3[..., 0] = st * np.cos(phi)
    grid3[..., 1] = st * np.sin(phi)
    grid3[..., 2] = ct
    local = grid3.reshape(-1, 3)

    rows = 2 * (n_rings + 1)
    grid = np.arange(rows * n_phi).reshape(rows, n_phi)
    # Quads between consecutive rings of the same hemisphere only (no face crosses
    # the rim).
    ring = np.r_[np.arange(n_rings), np.arange(n_rings) + n_rings + 1]
    a = grid[ring]
    b = grid[ring + 1]
    a1 = np.roll(a, -1, axis=1)
    b1 = np.roll(b, -1, axis=1)
    # θ grows downwards from the axis and φ anticlockwise about it: (a, b, b1) is
    # counter-clockwise seen from outside.
    faces = np.concatenate([np.stack([a, b, b1], -1).reshape(-1, 3),
                            np.stack([a, b1, a1], -1).reshape(-1, 3)])
    upper = np.zeros(rows * n_phi, dtype=bool)
    upper[: (n_rings + 1) * n_phi] = True
    for arr in (local, faces, upper):
        arr.flags.writeable = False
    return local, faces, upper


def sphere_mesh(
    n_rings: int, frame: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Unit sphere meshed as two latitude–longitude hemispheres about ``frame[2]``.

    The grid's pole is the acetabular axis, so the acetabular rim is a ring of vertices
    and the boundary of the weight-bearing area stays sharp: the rim ring is duplicated,
    one copy belongs to the loaded hemisphere and one to the unloaded one.

    Parameters
    ----------
    n_rings : int
        Rings per hemisphere; the grid has ``4 n_rings`` segments around, so cells are
        square at the rim (cell size 90°/n_rings).
    frame : ndarray, shape (3, 3)
        Rows e1, e2, e3 (axis) of the acetabular frame in model coordinates.

    Returns
    -------
    vertices : ndarray, shape (2 (n_rings + 1) 4 n_rings, 3)
        Unit vectors in the model frame (also the vertex normals).
    faces : ndarray, shape (2 · 2 n_rings · 4 n_rings, 3)
        Counter-clockwise (outward) triangles, indices into ``vertices`` (read-only).
    upper : ndarray of bool
        Whether a vertex belongs to the acetabular (loaded) hemisphere (read-only).
    """
    local, faces, upper = _local_sphere(int(n_rings))
    f = np.asarray(frame, dtype=float)
    # rows of frame are the local axes in model coordinates
    vertices = local @ f
    return vertices, faces, upper


def glb_bytes(
    positions: NDArray[np.float32],
    normals: NDArray[np.float32],
    colours: NDArray[np.uint8],
    faces: NDArray[np.uint32],
) -> bytes:
    """Binary glTF of one indexed triangle mesh with per-vertex RGBA colours.

    Parameters
    ----------
    positions, normals : ndarray (n, 3)
        Vertex positions and unit normals [scene units].
    colours : ndarray (n, 4) uint8
        Linear-RGB vertex colours with alpha (normalised integers).
    faces : ndarray (m, 3)
        Counter-clockwise triangles.
    """
    import json
    import struct

    pos = np.ascontiguousarray(positions, dtype="<f4")
    nrm = np.ascontiguousarray(normals, dtype="<f4")
    col = np.ascontiguousarray(colours, dtype=np.uint8)
    idx = np.ascontiguousarray(faces, dtype="<u4").reshape(-1)
    blobs = [idx.tobytes(), pos.tobytes(), nrm.tobytes(), col.tobytes()]
    offsets = np.cumsum([0] + [len(b) for b in blobs[:-1]]).tolist()  # all 4-aligned
    n = len(pos)
    views = [
        {"buffer": 0, "byteOffset": offsets[0], "byteLength": len(blobs[0]), "target": 34963},
        {"buffer": 0, "byteOffset": offsets[1], "byteLength": len(blobs[1]), "target": 34962},
        {"buffer": 0, "byteOffset": offsets[2], "byteLength": len(blobs[2]), "target": 34962},
        {"buffer": 0, "byteOffset": offsets[3], "byteLength": len(blobs[3]), "target": 34962},
    ]
    accessors = [
        {"bufferView": 0, "componentType": 5125, "count": int(idx.size), "type": "SCALAR"},
        {"bufferView": 1, "componentType": 5126, "count": n, "type": "VEC3",
         "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()},
        {"bufferView": 2, "componentType": 5126, "count": n, "type": "VEC3"},
        {"bufferView": 3, "componentType": 5121, "normalized": True, "count": n,
         "type": "VEC4"},
    ]
    doc = {
        "asset": {"version": "2.0", "generator": "hipstress viewer"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "articular sphere"}],
        "meshes": [{"name": "articular sphere", "primitives": [{
            "attributes": {"POSITION": 1, "NORMAL": 2, "COLOR_0": 3},
            "indices": 0, "material": 0, "mode": 4}]}],
        "materials": [{"name": "stress", "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.75}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": sum(len(b) for b in blobs)}],
    }
    chunk = json.dumps(doc, separators=(",", ":")).encode()
    chunk += b" " * (-len(chunk) % 4)  # JSON chunks are space-padded to 4 bytes
    binary = b"".join(blobs)
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(chunk) + 8 + len(binary)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(chunk), b"JSON"), chunk,
        struct.pack("<I4s", len(binary), b"BIN\0"), binary,
    ])


def _circle(
    centre: NDArray[np.float64], radius: float, scale: float, n: int = 128
) -> NDArray[np.float32]:
    """Segments of the circle at angular ``radius`` [rad] about unit ``centre``."""
    c = centre / np.linalg.norm(centre)
    helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(c, helper)
    u /= np.linalg.norm(u)
    v = np.cross(c, u)
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    pts = scale * (
        np.cos(radius) * c
        + np.sin(radius) * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
    )
    return np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)

