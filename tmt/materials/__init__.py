"""Procedural PBR material library: 600 tileable materials in 5 categories, with perceptual distances.

The committed ``data/spec.json`` defines every material; maps are synthesised on demand and
cached on disk; ``data/distances.npz`` holds the committed perceptual distance matrix.
pyrender-facing helpers live in :mod:`tmt.materials.render` and :mod:`tmt.materials.perceptual`
(imported explicitly, so that this package does not pull in OpenGL).
"""

from tmt.materials.library import Library, StaleDistancesError, load_library
from tmt.materials.spec import CATEGORIES, MaterialMaps, MaterialSpec, make_spec, spec_sha256
from tmt.materials.synth import synthesize

__all__ = [
    "CATEGORIES",
    "Library",
    "MaterialMaps",
    "MaterialSpec",
    "StaleDistancesError",
    "load_library",
    "make_spec",
    "spec_sha256",
    "synthesize",
]
