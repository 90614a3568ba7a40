"""Network inputs built from what each model's sidecar says, so inference matches training.

Every network sees the object framed the same way (``tmt.vision.crop``); the sidecars give
the margin, the fill outside the image and the per-channel normalisation.
"""

from __future__ import annotations

import numpy as np

from tmt.vision.crop import crop_resize, object_box


def normalise(rgb: np.ndarray, sidecar: dict, extra: np.ndarray | None = None) -> np.ndarray:
    """(S, S, 3) uint8 RGB [+ (S, S) mask channel] -> (C, S, S) float32 per the sidecar's mean/std."""
    norm = sidecar.get("normalisation") or sidecar["exemplar_normalisation"]
    channels = [rgb.astype(np.float32) / 255.0]
    if extra is not None:
        channels.append((extra > 0).astype(np.float32)[..., None])
    x = np.concatenate(channels, axis=-1)  # (S, S, C)
    x = (x - np.asarray(norm["mean"], np.float32)) / np.asarray(norm["std"], np.float32)
    return np.ascontiguousarray(np.moveaxis(x, -1, 0))


def framed(rgb: np.ndarray, mask: np.ndarray, sidecar: dict, *, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Crop ``rgb`` (h, w, 3) and ``mask`` (h, w) to the sidecar's framing at its input size."""
    prep = sidecar.get("preprocessing", {})
    margin = prep.get("crop_margin", prep.get("padding"))
    box = object_box(mask, margin) if margin is not None else object_box(mask)
    size = size or int(sidecar["input_size"])
    fill = prep.get("crop_fill", 255)
    return (
        crop_resize(rgb, box, size, fill=fill),
        crop_resize(mask.astype(np.uint8), box, size, nearest=True) > 0,
    )
