"""Procedural synthesis: one module per category, each turning a spec into a :class:`Surface`.

A family function returns linear-free "authoring" quantities (sRGB albedo, roughness,
metalness, height); :func:`synthesize` packs them into 8-bit glTF-layout maps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tmt.materials.noise import height_to_normal, to_uint8
from tmt.materials.spec import MaterialMaps, MaterialSpec

__all__ = ["Surface", "mix", "smoothstep", "synthesize"]


class Surface(NamedTuple):
    """Float maps of one material before quantisation.

    Attributes
    ----------
    albedo : (S, S, 3) float32, sRGB in [0, 1]
    roughness : (S, S) float32 in [0, 1]
    metalness : (S, S) float32 in [0, 1]
    height : (S, S) float32, tile-relative units (periodic)
    bump : float, slope multiplier for the normal map
    """

    albedo: np.ndarray
    roughness: np.ndarray
    metalness: np.ndarray
    height: np.ndarray
    bump: float


def mix(a, b, t: np.ndarray) -> np.ndarray:
    """Blend colours ``a`` and ``b`` ((3,) or (S, S, 3)) by weights ``t`` (S, S) -> (S, S, 3) float32."""
    t = np.asarray(t, np.float32)[..., None]
    return (np.asarray(a, np.float32) * (1 - t) + np.asarray(b, np.float32) * t).astype(np.float32)


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at ``e0`` to 1 at ``e1`` (float32)."""
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return (t * t * (3 - 2 * t)).astype(np.float32)


def synthesize(spec: MaterialSpec, size: int = 256) -> MaterialMaps:
    """Synthesise a material's maps (pure and deterministic: same spec and size, same bytes).

    Parameters
    ----------
    spec : MaterialSpec
    size : int
        Map side in pixels (a power of two is not required, 32 or more is sensible).

    Returns
    -------
    MaterialMaps
        ``(size, size, 3) uint8`` base colour, metallic-roughness and normal maps.
    """
    from tmt.materials.synth import fabric, leather, metal, plastic, wood

    module = {"wood": wood, "fabric": fabric, "leather": leather, "metal": metal, "plastic": plastic}[
        spec.category
    ]
    rng = np.random.default_rng(spec.seed)
    surf = module.synthesize(spec, size, rng)
    mr = np.empty((size, size, 3), np.uint8)
    mr[..., 0] = 255  # glTF leaves R unused
    mr[..., 1] = to_uint8(np.clip(surf.roughness, 0.02, 1.0))
    mr[..., 2] = to_uint8(surf.metalness)
    return MaterialMaps(
        base_color=to_uint8(surf.albedo),
        metallic_roughness=mr,
        normal=height_to_normal(surf.height.astype(np.float32), surf.bump),
    )
