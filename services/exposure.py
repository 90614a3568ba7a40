"""The photo's exposure lifted where it is too dark for the material network (a dim room, a light from behind).

The networks learnt the world under exposures within about -0.7..+0.5 EV of a well-lit studio; a photo whose
brightest tenth of the object is far darker than any of those shows them little texture to read. The material
heads read the object brightened in linear light until that tenth reaches what the world's dark views have, for
its category; which material of that category, and the pose and translation networks, the colour matching and the
previews, read the photo as it is (a dim light and a dark material look alike in a photo's brightness).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from services.colour_match import LUMINANCE
from services.photo import PreparedPhoto
from tmt.materials.noise import linear_to_srgb, srgb_to_linear

BRIGHT_FLOOR = 0.12  # linear luminance the object's 90th percentile is lifted to (about the real photos' 5th percentile)
MAX_GAIN = 4.0  # two stops at most: beyond that noise and JPEG blocks are all that is lifted


def exposure_gain(rgb: np.ndarray, mask: np.ndarray) -> float:
    """The gain (>= 1) that lifts the object's 90th-percentile linear luminance to ``BRIGHT_FLOOR``."""
    if not mask.any():
        return 1.0
    lum = srgb_to_linear(rgb[mask].astype(np.float64) / 255.0) @ LUMINANCE
    bright = float(np.percentile(lum, 90))
    return float(np.clip(BRIGHT_FLOOR / max(bright, 1e-4), 1.0, MAX_GAIN))


def _lifted(rgb: np.ndarray, mask: np.ndarray, gain: float) -> np.ndarray:
    out = rgb.copy()
    lin = srgb_to_linear(rgb[mask].astype(np.float64) / 255.0) * gain
    out[mask] = np.round(np.clip(linear_to_srgb(np.clip(lin, 0.0, 1.0)), 0, 1) * 255).astype(np.uint8)
    return out


def for_material_heads(photo: PreparedPhoto) -> PreparedPhoto:
    """``photo`` with its object lifted by ``exposure_gain`` (itself where no lift is needed)."""
    gain = exposure_gain(photo.rgb, photo.mask)
    if gain <= 1.0:
        return photo
    cutout = None if photo.cutout is None else _lifted(photo.cutout, photo.full_mask, gain)
    return replace(photo, rgb=_lifted(photo.rgb, photo.mask, gain), cutout=cutout, _framed={})


def categories_from_lifted(lifted: np.ndarray, seen: np.ndarray, material_category: np.ndarray) -> np.ndarray:
    """(R, M) material probabilities whose category totals are the lifted photo's readings and whose shares within
    a category are those of the photo as it is. ``material_category``: (M,) category index of each material."""
    n = int(material_category.max()) + 1
    one_hot = np.eye(n, dtype=np.float64)[material_category]  # (M, C)
    lifted_totals = lifted.astype(np.float64) @ one_hot  # (R, C)
    seen_totals = seen.astype(np.float64) @ one_hot
    within = seen / np.maximum(seen_totals @ one_hot.T, 1e-12)  # each material's share of its category, as seen
    return (within * (lifted_totals @ one_hot.T)).astype(np.float32)
