"""A library material in another colour: its base colour map scaled per channel in linear RGB.

The colour match (``services.colour_match``) gives a chosen material the photo's colour. A glTF
``baseColorFactor`` can only darken, and a photo is often lighter or more vivid than every library
material (the orange slipper chair is 33 Lab units from the nearest), so the scaled map itself is what
the renderer draws and the GLB carries. Relief, roughness and metalness stay the library material's.
"""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import linear_to_srgb, srgb_to_linear, to_uint8

Tint = tuple[float, float, float]  # linear-RGB gain on the base colour

MAX_GAIN = 4.0  # two stops either way: beyond it the map's own texture is lost in the clipping
NEUTRAL = 0.02  # a gain this close to 1 in every channel changes nothing a user could see
_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0)  # uint8 sRGB -> linear


def as_tint(gain) -> Tint | None:
    """The gain clamped to ``[1 / MAX_GAIN, MAX_GAIN]`` and rounded (equal tints share a texture);
    None when it is within ``NEUTRAL`` of 1 in every channel or not finite."""
    g = np.asarray(gain, np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or (g <= 0).any():
        return None
    g = np.clip(g, 1.0 / MAX_GAIN, MAX_GAIN)
    if np.abs(g - 1.0).max() < NEUTRAL:
        return None
    return tuple(round(float(v), 3) for v in g)  # type: ignore[return-value]


def tinted_base_color(base_color: np.ndarray, tint: Tint | None) -> np.ndarray:
    """(S, S, 3) uint8 sRGB base colour map scaled by ``tint`` in linear RGB (the map itself when None)."""
    if tint is None:
        return base_color
    out = np.empty_like(base_color)
    for c, gain in enumerate(tint):  # a 256-entry table per channel: exact, and 20x cheaper than per pixel
        out[..., c] = to_uint8(linear_to_srgb(_TO_LINEAR * np.float32(gain)))[base_color[..., c]]
    return out


def mean_albedo(base_color: np.ndarray) -> np.ndarray:
    """(3,) the map's mean linear-RGB albedo (what a part covered by it reflects on average)."""
    return srgb_to_linear(base_color.reshape(-1, 3) / 255.0).mean(axis=0)
