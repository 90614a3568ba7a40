"""Metric UV coordinates: ``u, v`` are surface coordinates in metres.

A renderer divides them by a material's physical tile size, so a 0.5 m wood texture tiles at the same
scale on a leg and on a table top.
"""

from __future__ import annotations

import numpy as np
import trimesh
from trimesh.visual import TextureVisuals

# For a face whose dominant normal is (axis, sign), the (u, v) axes and their signs. Side faces keep
# +Y as v, so grain and patterns stand upright; the choice makes u increase left to right seen from outside.
_UV_AXES = {
    (0, +1): ((2, -1.0), (1, +1.0)),
    (0, -1): ((2, +1.0), (1, +1.0)),
    (1, +1): ((0, +1.0), (2, -1.0)),
    (1, -1): ((0, +1.0), (2, +1.0)),
    (2, +1): ((0, +1.0), (1, +1.0)),
    (2, -1): ((0, -1.0), (1, +1.0)),
}


def axis_uv(points: np.ndarray, axis: int, sign: int) -> np.ndarray:
    """Project ``points`` onto the plane of a box face.

    Parameters
    ----------
    points : (n, 3) float
    axis : 0, 1 or 2, the face's normal axis
    sign : +1 or -1, the normal's direction along ``axis``

    Returns
    -------
    uv : (n, 2) float64, metres
    """
    (ua, us), (va, vs) = _UV_AXES[(axis, 1 if sign > 0 else -1)]
    return np.column_stack([us * points[:, ua], vs * points[:, va]])


def box_project_uv(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy of ``mesh`` with box-projected metric UVs.

    Each face is assigned to one of six classes by its dominant normal axis and sign; vertices used by
    several classes are duplicated so every class has its own seam-free UVs.

    Parameters
    ----------
    mesh : Trimesh with (n, 3) vertices and (m, 3) faces

    Returns
    -------
    Trimesh with (n', 3) vertices (n' >= n), the same (m, 3) face order, and ``visual.uv`` (n', 2)
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    if len(faces) == 0:
        return trimesh.Trimesh(
            verts, faces, visual=TextureVisuals(uv=np.zeros((len(verts), 2))), process=False
        )
    normals = np.asarray(mesh.face_normals)
    axis = np.abs(normals).argmax(axis=1)
    sign = np.take_along_axis(normals, axis[:, None], axis=1)[:, 0] >= 0
    cls = axis * 2 + sign  # (m,) in 0..5
    key = faces * 6 + cls[:, None]  # one new vertex per (old vertex, class)
    uniq, inverse = np.unique(key.ravel(), return_inverse=True)
    old = uniq // 6
    vcls = uniq % 6
    new_verts = verts[old]
    uv = np.zeros((len(uniq), 2))
    for c in range(6):  # six classes, not a loop over faces
        sel = vcls == c
        uv[sel] = axis_uv(new_verts[sel], c // 2, 1 if c % 2 else -1)
    return trimesh.Trimesh(new_verts, inverse.reshape(-1, 3), visual=TextureVisuals(uv=uv), process=False)


def has_uv(mesh: trimesh.Trimesh) -> bool:
    """Whether ``mesh`` carries one UV pair per vertex."""
    uv = getattr(mesh.visual, "uv", None)
    return uv is not None and len(uv) == len(mesh.vertices)
