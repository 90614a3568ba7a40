"""Which way is up in a GLB: glTF says +Y, but CAD and some DCC exports leave furniture Z-up.

A Z-up chair read as Y-up lies on its back, and every later step (pose, projection, part labels) sees a
shape it was never trained on. The caller can say (``up_axis="z"``); else the parts' names decide: parts
named as standing low (leg, foot, base, wheel, ...) have their centres below the shape's middle along up,
parts named as a top (top, tabletop, board, ...) above it. Without such names the file's +Y is kept, as
glTF defines it. On 100 generated shapes per category turned Z-up, the names tell 79 % of chairs, 94 % of
tables and 36 % of beds (a bed's named parts are mostly neither low nor high); none of 300 upright ones is
turned.

Geometry alone was tried and is not used: the part labeller, trained on upright shapes, is surer of its
labels on an upright generated shape (the right axis for 95-100 % of 120), but on the real GlamVelvetSofa
and sofa_03 it was surer with the sofas lying on their backs (by 0.17 and 0.14 in mean label
probability), so it would turn correct files over.

Only +Y and +Z (Blender's and most CAD tools' up) are candidates.
"""

from __future__ import annotations

import numpy as np
import trimesh

from tmt.labels.names import words

UP_AXES = ("auto", "y", "z")
# the names must tell +Y from +Z by this much (in shares of the shape's extent) before +Z is taken
NAMES_MARGIN = 0.1
# file coordinates of a Z-up file -> glTF's Y-up frame: +Z becomes +Y, +Y becomes -Z (Blender's export)
Z_UP_TO_Y_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
# Only parts that sit low, or high and centred in depth: a back or a headboard is high but also at the
# rear, and a Z-up file's +Y is the rear, so it would vote for the wrong axis.
_LOW = {"leg", "foot", "base", "wheel", "caster", "castor", "glide", "runner", "rocker", "skid", "sled"}
_HIGH = {"top", "tabletop", "desktop", "worktop", "countertop", "board"}


def _height_rank(name_lists: list[list[str]]) -> list[int]:
    """Per part: -1 for a name that says it stands low, +1 high, 0 when its names say neither."""
    ranks = []
    for names in name_lists:
        ws = {w for n in names for w in words(n)}
        ranks.append(int(bool(ws & _HIGH)) - int(bool(ws & _LOW)))
    return ranks


def _upness(centres: np.ndarray, ranks: np.ndarray) -> float:
    """How much an axis looks like up: high parts' centres above the middle, low parts' below it.

    ``centres`` are the parts' centres as shares of the shape's extent along the axis. Along the shape's
    depth, legs stand front and back and tops span it, so both average near the middle.
    """
    high = centres[ranks > 0].mean() - 0.5 if (ranks > 0).any() else 0.0
    low = 0.5 - centres[ranks < 0].mean() if (ranks < 0).any() else 0.0
    return float(high + low)


def _from_names(meshes: list[trimesh.Trimesh], name_lists: list[list[str]]) -> bool | None:
    """True for Z-up, False for Y-up, None when the names do not tell."""
    ranks = np.array(_height_rank(name_lists))
    if not ranks.any():
        return None
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    centres = (np.array([m.bounds.mean(axis=0) for m in meshes]) - lo) / np.maximum(hi - lo, 1e-12)
    y, z = _upness(centres[:, 1], ranks), _upness(centres[:, 2], ranks)
    if abs(y - z) < NAMES_MARGIN:
        return None
    return z > y


def detect_up(
    meshes: list[trimesh.Trimesh], name_lists: list[list[str]], up_axis: str = "auto"
) -> tuple[np.ndarray | None, str]:
    """(rotation to apply, how up was told): None and ``"file"`` when the file's +Y is up.

    ``meshes`` are the parts in the file's world frame, ``name_lists`` each part's node, mesh and
    material names. The source is ``"caller"`` when ``up_axis`` is ``"y"`` or ``"z"``, else ``"names"``
    when the names show +Z to be up.
    """
    if up_axis != "auto":  # read_glb has checked it is one of UP_AXES
        return (Z_UP_TO_Y_UP.copy() if up_axis == "z" else None), "caller"
    return (Z_UP_TO_Y_UP.copy(), "names") if _from_names(meshes, name_lists) else (None, "file")
