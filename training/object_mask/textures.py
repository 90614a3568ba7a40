"""The material library's albedo maps as scene dressing: floors, rugs, walls, curtains, props."""

from __future__ import annotations

import cv2
import numpy as np


class Textures:
    """The library's albedo maps (tileable), by category, for floors, rugs, walls and curtains."""

    def __init__(self, library) -> None:
        self.by_category: dict[str, list[np.ndarray]] = {}
        for spec in library.specs:
            self.by_category.setdefault(spec.category, []).append(library.maps(spec.id).base_color)

    def pick(self, rng: np.random.Generator, category: str | None = None) -> np.ndarray:
        category = category or str(rng.choice(sorted(self.by_category)))
        maps = self.by_category[category]
        return maps[int(rng.integers(len(maps)))]


def tile(texture: np.ndarray, h: int, w: int, scale: float) -> np.ndarray:
    """The texture repeated over (h, w) at ``scale`` (its side in output pixels)."""
    side = max(4, round(scale))
    small = cv2.resize(texture, (side, side), interpolation=cv2.INTER_AREA)
    reps = (h // side + 2, w // side + 2, 1)
    return np.tile(small, reps)[:h, :w].astype(np.float32)
