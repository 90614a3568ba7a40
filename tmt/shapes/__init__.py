"""Procedural part-segmented chairs, tables and beds, and their GLB reading and writing.

>>> shape = generate_shape("chair", seed=7)
>>> data = write_glb(shape, "chair.glb")
>>> again = read_glb("chair.glb")
"""

from __future__ import annotations

import numpy as np

from tmt.shapes.families import Builder, FamilyFn
from tmt.shapes.families import bed as _bed
from tmt.shapes.families import chair as _chair
from tmt.shapes.families import table as _table
from tmt.shapes.glb_io import read_glb, write_glb
from tmt.shapes.model import Part, Shape

_BUILDERS: dict[str, dict[str, FamilyFn]] = {
    "chair": _chair.FAMILIES,
    "table": _table.FAMILIES,
    "bed": _bed.FAMILIES,
}
FAMILIES: dict[str, tuple[str, ...]] = {cat: tuple(fams) for cat, fams in _BUILDERS.items()}


def generate_shape(category: str, seed: int, family: str | None = None) -> Shape:
    """A new shape of ``category``, fully determined by ``(category, seed, family)``.

    With ``family`` None the family is drawn from the seed too. Only ``np.random.default_rng(seed)``
    is used, so results do not depend on global random state.
    """
    if category not in _BUILDERS:
        raise ValueError(f"unknown category {category!r}; expected one of {', '.join(_BUILDERS)}")
    rng = np.random.default_rng(seed)
    names = FAMILIES[category]
    if family is None:
        family = names[int(rng.integers(len(names)))]
    elif family not in _BUILDERS[category]:
        raise ValueError(f"unknown {category} family {family!r}; expected one of {', '.join(names)}")
    builder = Builder(category, rng)
    _BUILDERS[category][family](builder)
    return builder.shape(family, f"{category}_{family}_{seed}")


def family_error(category: str, family: str | None) -> str | None:
    """The CLI message for a family the category does not have; None when ``family`` is None or known."""
    if family is None or family in FAMILIES[category]:
        return None
    return f"unknown {category} family {family!r}; choose from {', '.join(FAMILIES[category])}"


__all__ = ["FAMILIES", "Part", "Shape", "family_error", "generate_shape", "read_glb", "write_glb"]
