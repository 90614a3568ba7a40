"""UV mapping for shapes without usable UVs: box projection against xatlas, by speed and stretch.

Tileable materials need no atlas, only UVs whose scale is uniform (a 0.5 m wood tile must be
0.5 m everywhere). Stretch per face is sqrt(UV area / surface area) after scaling each method
to metres overall; 1.0 everywhere is a perfect metric mapping. Seams are counted as the share
of vertices a method duplicates.
"""

from __future__ import annotations

import time

import numpy as np
import trimesh

from tmt.shapes.uv import box_project_uv


def _areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = points[faces]
    if points.shape[1] == 2:
        a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        return 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def stretch_figures(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, uv_faces: np.ndarray) -> dict:
    area3 = _areas(vertices, faces)
    area2 = _areas(uv, uv_faces)
    keep = area3 > 1e-12
    scale = area3[keep].sum() / max(area2[keep].sum(), 1e-12)  # to metres overall
    stretch = np.sqrt(area2[keep] * scale / area3[keep])
    weights = area3[keep] / area3[keep].sum()
    return {
        "stretch_p05": round(float(np.percentile(stretch, 5)), 3),
        "stretch_median": round(float(np.median(stretch)), 3),
        "stretch_p95": round(float(np.percentile(stretch, 95)), 3),
        "area_within_20pct": round(float(weights[np.abs(stretch - 1.0) <= 0.2].sum()), 3),
    }


def compare(mesh: trimesh.Trimesh) -> dict:
    """Both methods on one mesh: seconds, stretch figures, vertex duplication."""
    import xatlas

    out = {"faces": len(mesh.faces)}
    t = time.perf_counter()
    boxed = box_project_uv(mesh)
    out["box_projection"] = {
        "seconds": round(time.perf_counter() - t, 4),
        **stretch_figures(mesh.vertices, mesh.faces, np.asarray(boxed.visual.uv), np.asarray(boxed.faces)),
        "vertex_growth": round(len(boxed.vertices) / len(mesh.vertices), 3),
    }
    t = time.perf_counter()
    vmapping, indices, uvs = xatlas.parametrize(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32))
    out["xatlas"] = {
        "seconds": round(time.perf_counter() - t, 4),
        **stretch_figures(mesh.vertices, mesh.faces, uvs.astype(np.float64), indices.astype(np.int64)),
        "vertex_growth": round(len(vmapping) / len(mesh.vertices), 3),
    }
    return out
