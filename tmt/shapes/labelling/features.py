"""What the part labeller sees of a part: its geometry and its place in the whole, as fixed-size numbers.

Everything is measured in the shape's frame (glTF: Y up, metres, front towards +Z) from triangle areas,
centres and normals, so it does not depend on how finely a mesh is tessellated: a real asset's 40k-face
cushion and a generated 200-face box of the same size give the same numbers.
"""

from __future__ import annotations

import numpy as np
import trimesh

HEIGHT_BINS = 8  # up-facing area by height band: where the seat, the top, the mattress lie
PART_FEATURES = 28
SHAPE_FEATURES = 7 + 2 * HEIGHT_BINS


def _surface(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(area (m,), centre (m, 3), unit normal (m, 3)) of the triangles with any area."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double = np.linalg.norm(cross, axis=1)
    keep = double > 1e-14
    return double[keep] / 2, tri[keep].mean(axis=1), cross[keep] / double[keep, None]


def _band_area(height: np.ndarray, area: np.ndarray) -> np.ndarray:
    bins = np.clip((height * HEIGHT_BINS).astype(int), 0, HEIGHT_BINS - 1)
    return np.bincount(bins, weights=area, minlength=HEIGHT_BINS)


def shape_and_part_features(meshes: list[trimesh.Trimesh]) -> tuple[np.ndarray, np.ndarray]:
    """(shape features (SHAPE_FEATURES,), part features (len(meshes), PART_FEATURES)), float32."""
    surfaces = [_surface(m) for m in meshes]
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    ext = np.maximum(hi - lo, 1e-6)
    size = ext.max()
    mid = (lo + hi) / 2
    total_area = max(sum(float(a.sum()) for a, _, _ in surfaces), 1e-12)

    up_all = np.zeros(HEIGHT_BINS)
    any_all = np.zeros(HEIGHT_BINS)
    for area, centre, normal in surfaces:
        height = (centre[:, 1] - lo[1]) / ext[1]
        up_all += _band_area(height, area * (normal[:, 1] > 0.7))
        any_all += _band_area(height, area)
    shape = np.concatenate(
        [
            ext / size,
            np.log(ext),
            [np.log(len(meshes))],
            up_all / total_area,
            any_all / total_area,
        ]
    )

    bounds = np.array([m.bounds for m in meshes])  # (parts, 2, 3)
    extents = bounds[:, 1] - bounds[:, 0]
    centres = bounds.mean(axis=1)
    rows = []
    for mesh, (area, centre, normal), part_ext in zip(meshes, surfaces, extents):
        a = max(float(area.sum()), 1e-12)
        c = (area[:, None] * centre).sum(axis=0) / a if len(area) else mesh.bounds.mean(axis=0)
        b_lo, b_hi = (mesh.bounds - lo) / ext
        sorted_ext = np.sort(part_ext)[::-1] / size
        ny = normal[:, 1] if len(area) else np.zeros(0)
        # Parts of the same size elsewhere: legs come in fours, slats in rows, arms in pairs.
        twins = np.sum(np.all(np.abs(extents - part_ext) <= 0.1 * np.maximum(part_ext, 0.01), axis=1)) - 1
        # A mirror image across the x = mid plane: what sets the left arm apart from the seat.
        mirrored = np.array([2 * mid[0] - c[0], c[1], c[2]])
        mirror_gap = np.min(np.linalg.norm(centres - mirrored, axis=1)) / size
        rows.append(
            np.concatenate(
                [
                    b_lo,
                    b_hi,
                    (c - lo) / ext,
                    [abs(c[0] - mid[0]) / (ext[0] / 2), abs(c[2] - mid[2]) / (ext[2] / 2)],
                    part_ext / ext,
                    sorted_ext,
                    [sorted_ext[2] / max(sorted_ext[0], 1e-9), sorted_ext[1] / max(sorted_ext[0], 1e-9)],
                    [a / total_area, np.log(a / total_area)],
                    [
                        float((area * (ny > 0.7)).sum()) / a,
                        float((area * (ny < -0.7)).sum()) / a,
                        float((area * (np.abs(ny) < 0.3)).sum()) / a,
                    ],
                    [float(b_lo[1] < 0.02), np.log1p(max(twins, 0)), min(mirror_gap, 1.0)],
                    [np.log(max(part_ext.max(), 1e-4))],
                ]
            )
        )
    parts = np.asarray(rows, dtype=np.float32)
    assert parts.shape[1] == PART_FEATURES, parts.shape
    return shape.astype(np.float32), parts
