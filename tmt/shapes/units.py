"""The unit a GLB was modelled in, told from its size: the pipeline works in metres.

glTF says metres, but CAD and DCC exports of furniture often come in centimetres or millimetres. Furniture
is ~0.3 to ~3 m across, so a scene more than ``CENTIMETRES_ABOVE`` units across is taken to be in
centimetres, and one more than ``MILLIMETRES_ABOVE`` in millimetres (the bands meet where a 4 m sofa in
centimetres would be a 0.4 m stool in millimetres). The size comes from the POSITION accessors' ``min`` and
``max``, which glTF requires, so it is known before any geometry is decoded. Z-up files are not detected:
glTF is Y-up by definition, and an up axis is not reliably told from a bounding box.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # glb_io imports this module
    from tmt.shapes.glb_io import _Doc

CENTIMETRES_ABOVE = 30.0
MILLIMETRES_ABOVE = 400.0
_CORNERS = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=np.float64)  # (8, 3)


def _position_box(d: _Doc, prim: Any) -> np.ndarray | None:
    """(2, 3) float64: a primitive's POSITION min and max, or None when not declared."""
    if not isinstance(prim, dict) or prim.get("mode", 4) not in (4, 5, 6):
        return np.empty((0, 3))
    acc = d.item("accessors", prim["attributes"]["POSITION"])
    try:
        box = np.array([acc["min"], acc["max"]], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        return None
    if box.shape != (2, 3) or not np.isfinite(box).all():
        return None
    dtype, _ = d.accessor_layout(prim["attributes"]["POSITION"])
    if acc.get("normalized") and dtype.kind in "iu":  # min and max hold the stored integers
        box = np.maximum(box / float(np.iinfo(dtype).max), -1.0)
    return box


def scene_extent(d: _Doc, mesh_nodes: list[tuple[int, np.ndarray]]) -> float | None:
    """The largest side of the scene's world bounding box (file units), None if a bound is missing."""
    points = []
    for node_i, world in mesh_nodes:
        for prim in d.item("meshes", d.item("nodes", node_i)["mesh"]).get("primitives", []):
            box = _position_box(d, prim)
            if box is None:
                return None
            if len(box):
                corners = box[0] + _CORNERS * (box[1] - box[0])  # (8, 3)
                points.append(corners @ world[:3, :3].T + world[:3, 3])
    if not points:
        return None
    points = np.concatenate(points)
    return float((points.max(axis=0) - points.min(axis=0)).max())


def metric_frame(d: _Doc, mesh_nodes: list[tuple[int, np.ndarray]]) -> np.ndarray | None:
    """(4, 4) float64 scaling the file's coordinates to metres, or None when they already are metres."""
    extent = scene_extent(d, mesh_nodes)
    if extent is None or extent <= CENTIMETRES_ABOVE:
        return None
    scale = 0.001 if extent > MILLIMETRES_ABOVE else 0.01
    return np.diag([scale, scale, scale, 1.0])
