"""The part-segmented shape: named, labelled meshes in metres (glTF Y-up, on y=0, front towards +Z)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass
class Part:
    """One labelled piece of a shape.

    ``name`` is unique within the shape (``leg_2``); ``label`` is a full PartNet path from
    ``tmt.labels.vocabulary(category)`` (a leaf for generated shapes); ``mesh`` is in metres with outward
    normals, and ``mesh.visual.uv`` holds metric UVs (n, 2). ``transform`` is the (4, 4) float64 world
    matrix of the node the part was read from, into the mesh's coordinates (``Shape.frame`` @ the file's
    node world matrix; None for generated shapes); the mesh is already in world coordinates, the matrix
    only lets a writer keep the input's node layout. ``label_source`` says how the label was found
    (``generated``, ``extras``, ``name``, ``geometry`` or ``none``) and ``label_confidence`` how sure it is
    (1 for a label the file states, the part labeller's probability).
    """

    name: str
    label: str
    mesh: trimesh.Trimesh
    transform: np.ndarray | None = field(default=None, compare=False)
    label_source: str = field(default="generated", compare=False)
    label_confidence: float = field(default=1.0, compare=False)


@dataclass
class Shape:
    """A part-segmented object of one category (``chair``, ``table`` or ``bed``).

    ``frame`` is the (4, 4) float64 matrix that took the input file's coordinates to the parts' metres and
    Y-up axes (a uniform scale for a file in centimetres or millimetres, a rotation for a Z-up file; None
    when the file was in metres and Y-up, or the shape was generated): a writer applies its inverse to give
    back the file's own units and axes. ``up_source`` says how up was told (``tmt.shapes.up_axis``):
    ``file`` (glTF's +Y kept), ``names`` (+Z found to be up from the part names) or ``caller``.
    ``category_source`` says where a read shape's category came from: ``caller``, ``file`` (labels,
    extras or names) or ``geometry`` (the part labeller).
    """

    category: str
    family: str
    name: str
    parts: list[Part] = field(default_factory=list)
    frame: np.ndarray | None = field(default=None, compare=False)
    category_source: str = field(default="generated", compare=False)
    up_source: str = field(default="generated", compare=False)

    def face_count(self) -> int:
        return int(sum(len(p.mesh.faces) for p in self.parts))

    def bounds(self) -> np.ndarray:
        """(2, 3) float64: the min and max corner over all parts."""
        b = np.array([p.mesh.bounds for p in self.parts])  # (parts, 2, 3)
        return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])

    def labels(self) -> list[str]:
        """The distinct part labels, in first-use order."""
        return list(dict.fromkeys(p.label for p in self.parts))
