"""Photo-like backgrounds to composite renders over: studio sweeps, rooms, blurred clutter.

In-the-wild product photos are mostly on white or plain backdrops, so those dominate;
rooms (a wall over a floor) and out-of-focus clutter cover the rest.
"""

from __future__ import annotations

import cv2
import numpy as np

KINDS = ("studio_white", "studio_colour", "room", "clutter")
_WEIGHTS = (0.4, 0.2, 0.25, 0.15)


def sample_background(rng: np.random.Generator, size: int, kind: str | None = None) -> tuple[str, np.ndarray]:
    """A background image.

    Returns
    -------
    kind : str
    image : (size, size, 3) uint8 sRGB
    """
    kind = kind or str(rng.choice(KINDS, p=_WEIGHTS))
    y = np.linspace(0.0, 1.0, size, dtype=np.float32)[:, None, None]
    x = np.linspace(-1.0, 1.0, size, dtype=np.float32)[None, :, None]
    if kind == "studio_white":
        base = rng.uniform(0.88, 1.0)
        img = np.full((size, size, 3), base, np.float32) - 0.08 * y * rng.uniform(0, 1)
        img = img * (1 - 0.08 * x**2)
    elif kind == "studio_colour":
        colour = rng.uniform(0.3, 0.9, size=3).astype(np.float32)
        img = colour[None, None, :] * (1.0 - 0.25 * y) * (1 - 0.1 * x**2)
    elif kind == "room":
        horizon = rng.uniform(0.45, 0.75)
        wall = rng.uniform(0.5, 0.95, size=3).astype(np.float32)
        floor = rng.uniform(0.2, 0.6, size=3).astype(np.float32) * np.array([1.0, 0.85, 0.7], np.float32)
        soft = 1.0 / (1.0 + np.exp(-(y - horizon) * 80.0))
        img = wall * (1 - soft) + floor * soft
        grain = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), size / 60)
        img = img * (1.0 + 0.04 * grain[..., None])
    elif kind == "clutter":
        # Out-of-focus interior: muted tones around one random room colour, not a rainbow.
        tone = rng.uniform(0.3, 0.8, size=3).astype(np.float32)
        blobs = tone + rng.normal(0, 0.12, (8, 8, 3)).astype(np.float32) + rng.normal(0, 0.1, (8, 8, 1)).astype(np.float32)
        img = cv2.resize(blobs, (size, size), interpolation=cv2.INTER_CUBIC)
        img = cv2.GaussianBlur(img, (0, 0), size / 25)
    else:
        raise ValueError(f"unknown background {kind!r}; expected one of {', '.join(KINDS)}")
    return kind, (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def composite(rgba: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Composite a render over a background.

    rgba : (h, w, 4) uint8, premultiplied (the multisampled render resolves edges against a
    transparent black clear colour), background : (h, w, 3) uint8 -> (h, w, 3) uint8
    """
    alpha = rgba[..., 3:4].astype(np.float32) / 255.0
    out = rgba[..., :3].astype(np.float32) + background.astype(np.float32) * (1.0 - alpha)
    return (out + 0.5).astype(np.uint8)
