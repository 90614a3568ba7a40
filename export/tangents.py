"""Per-vertex tangent frames for normal mapping (glTF ``TANGENT``).

glTF's bitangent is ``cross(normal, tangent.xyz) * tangent.w`` and its normal maps are +Y up, i.e. the
bitangent points towards increasing ``v`` of our metric UVs (``v`` up; the file stores ``t = 1 - v``).
The tangent points towards increasing ``u``.
"""

from __future__ import annotations

import numpy as np

# A face whose UV area (du1 * dv2 - du2 * dv1, in m^2 for metric UVs) is at most this is degenerate.
_UV_AREA_EPS = 1e-14
_REL_EPS = 1e-6


def _accumulate(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) sums of ``values`` (k, 3) grouped by ``index`` (k,)."""
    return np.column_stack([np.bincount(index, weights=values[:, c], minlength=n) for c in range(3)])


def _any_perpendicular(normals: np.ndarray) -> np.ndarray:
    """(n, 3) unit vectors perpendicular to the unit ``normals`` (n, 3)."""
    # Cross with the world axis least aligned with the normal: never parallel.
    axis = np.zeros_like(normals)
    axis[np.arange(len(normals)), np.abs(normals).argmin(axis=1)] = 1.0
    t = np.cross(normals, axis)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def vertex_tangents(
    vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, normals: np.ndarray
) -> np.ndarray:
    """Tangents from positions and UVs, accumulated per vertex and orthogonalised against the normals.

    Each face contributes ``dP/du`` and ``dP/dv`` scaled by its UV area (so large faces weigh more and
    faces with degenerate UVs contribute nothing). A vertex without a usable contribution gets an
    arbitrary tangent perpendicular to its normal and ``w = +1``.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    uv : (n, 2) float, ``v`` up
    normals : (n, 3) float, unit length

    Returns
    -------
    tangents : (n, 4) float64
        unit ``xyz`` perpendicular to the normal; ``w`` is +1 or -1 (handedness).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    t = np.asarray(uv, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    n = len(v)
    if len(f):
        e1 = v[f[:, 1]] - v[f[:, 0]]  # (m, 3)
        e2 = v[f[:, 2]] - v[f[:, 0]]
        d1 = t[f[:, 1]] - t[f[:, 0]]  # (m, 2)
        d2 = t[f[:, 2]] - t[f[:, 0]]
        r = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]  # (m,) signed UV area * 2
        # dP/du = (e1 dv2 - e2 dv1) / r; multiplying by |r| weights by UV area and skips the division.
        s = np.where(np.abs(r) > _UV_AREA_EPS, np.sign(r), 0.0)[:, None]
        tan_f = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * s
        bit_f = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * s
        corners = f.ravel()
        tan = _accumulate(corners, np.repeat(tan_f, 3, axis=0), n)
        bit = _accumulate(corners, np.repeat(bit_f, 3, axis=0), n)
    else:
        tan = np.zeros((n, 3))
        bit = np.zeros((n, 3))
    # Gram-Schmidt against the shading normal; a tangent (nearly) along the normal is unusable.
    before = np.linalg.norm(tan, axis=1)
    tan -= nrm * np.einsum("ij,ij->i", tan, nrm)[:, None]
    length = np.linalg.norm(tan, axis=1)
    ok = (before > 0.0) & (length > _REL_EPS * before)
    out = np.empty((n, 4))
    out[:, :3] = _any_perpendicular(nrm)
    out[ok, :3] = tan[ok] / length[ok, None]
    handed = np.einsum("ij,ij->i", np.cross(nrm, out[:, :3]), bit)
    out[:, 3] = np.where(handed < 0.0, -1.0, 1.0)
    return out
