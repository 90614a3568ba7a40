"""Colours for label maps, so a person can read a semantic projection."""

from __future__ import annotations

import numpy as np


def label_palette(n: int = 256) -> np.ndarray:
    """(n, 3) uint8 distinct colours; entry 0 (background) is black. Golden-ratio hues."""
    import colorsys

    colours = np.zeros((n, 3), np.uint8)
    for i in range(1, n):
        h = (i * 0.618033988749895) % 1.0
        r, g, b = colorsys.hsv_to_rgb(h, 0.55 + 0.45 * ((i * 7) % 3) / 2, 0.95 - 0.3 * ((i * 5) % 2))
        colours[i] = (int(r * 255), int(g * 255), int(b * 255))
    return colours


def colorize_labels(labels: np.ndarray) -> np.ndarray:
    """labels : (h, w) integer ids -> (h, w, 3) uint8 colours."""
    return label_palette()[np.clip(labels, 0, 255).astype(np.intp)]
