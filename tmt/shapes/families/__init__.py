"""Structural families of procedural furniture, and the helpers they share.

A family is a function ``build(b: Builder) -> None`` that draws its continuous parameters from ``b.rng``
and adds labelled parts; ``Builder.shape`` then puts the result on the floor, centred on x = z = 0.
Labels are given relative to the category root (``chair_base/regular_leg_base/leg``) and checked to be
leaf paths of the vocabulary when added.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh

from tmt.labels import vocabulary
from tmt.shapes import primitives as P
from tmt.shapes.model import Part, Shape


class Builder:
    """Collects the parts of one shape."""

    def __init__(self, category: str, rng: np.random.Generator) -> None:
        self.category = category
        self.rng = rng
        self.parts: list[Part] = []
        vocab = vocabulary(category)
        self._leaves = set(vocab.leaves)
        self._names: set[str] = set()

    def u(self, lo: float, hi: float) -> float:
        """A uniform draw in [lo, hi)."""
        return float(self.rng.uniform(lo, hi))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def pick(self, options):
        return options[int(self.rng.integers(len(options)))]

    def add(self, name: str, label: str, *meshes: trimesh.Trimesh) -> None:
        """Add one part made of ``meshes`` under a label relative to the category root."""
        full = f"{self.category}/{label}"
        if full not in self._leaves:
            raise ValueError(f"{full!r} is not a leaf label of {self.category}")
        if name in self._names:
            raise ValueError(f"duplicate part name {name!r}")
        self._names.add(name)
        self.parts.append(Part(name, full, meshes[0] if len(meshes) == 1 else P.merge(list(meshes))))

    def add_all(self, base: str, label: str, meshes: list[trimesh.Trimesh]) -> None:
        """Add ``base_0``, ``base_1``... sharing one label."""
        start = sum(n.startswith(base + "_") for n in self._names)
        for k, mesh in enumerate(meshes):
            self.add(f"{base}_{start + k}", label, mesh)

    def shape(self, family: str, name: str) -> Shape:
        """The finished shape, standing on y = 0 and centred on x = z = 0."""
        shape = Shape(self.category, family, name, self.parts)
        lo, hi = shape.bounds()
        offset = np.array([-(lo[0] + hi[0]) / 2, -lo[1], -(lo[2] + hi[2]) / 2])
        for part in self.parts:
            part.mesh.apply_translation(offset)
        return shape


# ---------------------------------------------------------------------------------------------- legs


def leg(
    b: Builder, top, bottom, thickness: float, style: str, taper: float = 0.8, bevel: float = 0.004
) -> trimesh.Trimesh:
    """A leg from ``top`` to ``bottom`` (3-points); ``thickness`` is at the top, ``taper`` the foot ratio.

    Styles: ``round`` (tapered cylinder), ``square`` (tapered bevelled box), ``turned`` (lathe with beads).
    """
    top, bottom = np.asarray(top, float), np.asarray(bottom, float)
    length = float(np.linalg.norm(top - bottom))
    if style == "round":
        mesh = P.cylinder(thickness / 2 * taper, thickness / 2, length, 16, bevel=min(bevel, thickness / 6))
    elif style == "square":
        mesh = P.rounded_box((thickness * taper, length, thickness * taper), min(bevel, thickness / 5), 2)
        mesh = P.taper(mesh, 1 / taper)
        mesh.apply_translation((0, length / 2, 0))
    else:
        mesh = P.lathe(turned_profile(b, length, thickness / 2, taper), 12)
    return P.along(mesh, bottom, top)


def turned_profile(b: Builder, length: float, radius: float, taper: float) -> np.ndarray:
    """(k, 2) lathe profile of a turned spindle: a tapered shaft with a few beads and a square-ish top."""
    t = np.linspace(0, 1, 26)
    beads = np.zeros_like(t)
    for c in b.rng.uniform(0.15, 0.85, size=int(b.rng.integers(1, 4))):
        beads += 0.3 * np.exp(-(((t - c) / 0.05) ** 2))
    r = radius * (taper + (1 - taper) * t) * (1 + beads)
    r[t > 0.8] = radius * 1.05  # the block where rails are joined
    prof = np.column_stack([r, t * length])
    return np.concatenate([[(0, 0)], prof, [(0, length)]])


def ring_between(points: np.ndarray, radius: float) -> list[trimesh.Trimesh]:
    """Straight rods joining consecutive ``points`` (k, 3) in a closed loop (box stretchers)."""
    return [P.rod(points[k], points[(k + 1) % len(points)], radius, radius, 10) for k in range(len(points))]


FamilyFn = Callable[[Builder], None]
