"""Camera-like degradations of a render, so the material network meets photographs in training.

A real photo differs from our renders in white balance, exposure, blur, sensor noise, JPEG
artefacts and resolution; each is drawn per image here. Exposure and white balance act in
linear light, as a camera's would.
"""

from __future__ import annotations

import cv2
import numpy as np


def _to_linear(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


SMALL_PHOTOS = (0.3, 0.35)  # (share of images, smallest scale): a small photo, upscaled, scaled to between it and 0.8
CAST_SATURATION = 0.6  # the strongest coloured light's gain spread: (1 - 0.6) to (1 + 0.6) across channels


def _light_gain(rng: np.random.Generator) -> np.ndarray:
    """A coloured light's per-channel gain: a random hue, saturation up to CAST_SATURATION, mean 1."""
    hue, saturation = rng.uniform(0, 2 * np.pi), rng.uniform(0.15, CAST_SATURATION)
    gain = 1.0 + saturation * np.cos(hue - np.array([0.0, 2.0, 4.0]) * np.pi / 3.0)
    return (gain / gain.mean()).astype(np.float32)


def coloured_light(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Linear (h, w, 3) light under two coloured lights from either side: gains blended along a random direction,
    as a lamp of one colour and a window of another would tint a room (not a global white-balance shift)."""
    h, w = x.shape[:2]
    angle, steepness = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 3.0)  # steep: the change falls on the object
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    t = steepness * (np.cos(angle) * (xx / max(w - 1, 1) - 0.5) + np.sin(angle) * (yy / max(h - 1, 1) - 0.5)) + 0.5
    t = np.clip(t, 0, 1)[..., None]
    return x * ((1 - t) * _light_gain(rng) + t * _light_gain(rng))


def photo_degrade(
    rgb: np.ndarray,
    rng: np.random.Generator,
    strength: float = 1.0,
    small: tuple[float, float] = SMALL_PHOTOS,
    coloured_lights: float = 0.0,
) -> tuple[np.ndarray, dict]:
    """(h, w, 3) uint8 -> a degraded copy and what was applied. ``strength`` 0 returns the input.
    ``coloured_lights``: the share of images lit by two coloured lights (``coloured_light``)."""
    if strength <= 0:
        return rgb, {}
    s = strength
    x = _to_linear(rgb.astype(np.float32) / 255.0)
    # White balance: a colour-temperature shift (blue <-> amber) plus a small green-magenta tint.
    warmth, tint = rng.uniform(-0.18, 0.18) * s, rng.normal(0, 0.03) * s
    gains = np.array([1.0 + warmth, 1.0 + tint, 1.0 - warmth], np.float32)
    exposure = float(2.0 ** (rng.uniform(-0.7, 0.5) * s))
    x = x * gains * exposure
    applied = {"warmth": round(float(warmth), 3), "exposure": round(exposure, 3)}
    if coloured_lights > 0 and rng.random() < coloured_lights:  # no draw when off: the default stream is unchanged
        x = coloured_light(x, rng)
        applied["coloured_lights"] = True
    out = _to_srgb(x)
    contrast = 1.0 + rng.uniform(-0.15, 0.15) * s
    out = np.clip((out - 0.5) * contrast + 0.5, 0, 1)
    out = (out * 255.0 + 0.5).astype(np.uint8)
    h, w = out.shape[:2]
    if rng.random() < small[0] * s:  # a small photo, upscaled
        factor = rng.uniform(small[1], 0.8)
        shrunk = cv2.resize(out, (max(8, int(w * factor)), max(8, int(h * factor))), interpolation=cv2.INTER_AREA)
        out = cv2.resize(shrunk, (w, h), interpolation=cv2.INTER_LINEAR)
        applied["downscale"] = round(float(factor), 3)
    if rng.random() < 0.4 * s:
        sigma = float(rng.uniform(0.3, 1.2))
        out = cv2.GaussianBlur(out, (0, 0), sigma)
        applied["blur"] = round(sigma, 3)
    if rng.random() < 0.6 * s:
        sigma = float(rng.uniform(1.0, 6.0))
        noisy = out.astype(np.float32) + rng.normal(0, sigma, out.shape).astype(np.float32)
        out = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
        applied["noise"] = round(sigma, 3)
    if rng.random() < 0.6 * s:
        quality = int(rng.integers(35, 95))
        ok, data = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
        if ok:
            out = cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            applied["jpeg"] = quality
    return out, applied
