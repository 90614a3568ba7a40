"""Object-centred square crops: the framing every network is trained on and fed at inference.

A photo and a render of the same object from the same view differ in distance and image
position; cropping both to a square around the object's mask, with the same margin, makes
them line up up to the object's own shape, so the pose network need not predict the
camera's distance or offset exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MARGIN = 0.08  # share of the square's side left around the object's bounding box


@dataclass(frozen=True)
class CropBox:
    """A square window in source-image pixels: top-left corner and side (may reach outside the image)."""

    x0: int
    y0: int
    side: int

    def to_json(self) -> dict:
        return {"x0": self.x0, "y0": self.y0, "side": self.side}


def object_box(mask: np.ndarray, margin: float = MARGIN) -> CropBox:
    """The square box around ``mask`` ((h, w) bool) with ``margin`` on each side.

    An empty mask gives the whole image's centred square.
    """
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    if len(xs) == 0:
        side = max(h, w)
        return CropBox((w - side) // 2, (h - side) // 2, side)
    x_lo, x_hi, y_lo, y_hi = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    extent = max(x_hi - x_lo, y_hi - y_lo)
    side = max(int(np.ceil(extent / (1.0 - 2.0 * margin))), 1)
    cx, cy = (x_lo + x_hi) / 2.0, (y_lo + y_hi) / 2.0
    return CropBox(int(round(cx - side / 2.0)), int(round(cy - side / 2.0)), side)  # noqa: RUF046 - numpy floats


def crop_resize(image: np.ndarray, box: CropBox, size: int, *, nearest: bool = False, fill=0) -> np.ndarray:
    """Cut ``box`` out of ``image`` (padding with ``fill`` outside it) and resize to ``size``².

    image : (h, w) or (h, w, c) array. ``nearest`` for label maps and masks (no blended values).
    """
    h, w = image.shape[:2]
    pad = max(0, -box.x0, -box.y0, box.x0 + box.side - w, box.y0 + box.side - h)
    if pad:
        widths = ((pad, pad), (pad, pad)) + ((0, 0),) * (image.ndim - 2)
        image = np.pad(image, widths, mode="constant", constant_values=fill)
    x0, y0 = box.x0 + pad, box.y0 + pad
    window = image[y0 : y0 + box.side, x0 : x0 + box.side]
    interp = cv2.INTER_NEAREST if nearest else (cv2.INTER_AREA if box.side > size else cv2.INTER_LINEAR)
    return cv2.resize(window, (size, size), interpolation=interp)


def resize_rgb(rgb: np.ndarray, size: int) -> np.ndarray:
    """A square image at ``size`` px (area-averaged down, as the networks' inputs are)."""
    return rgb if rgb.shape[0] == size else cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)


def resize_mask(mask: np.ndarray, size: int, keep_values: bool = False) -> np.ndarray:
    """A square mask at ``size`` px, nearest-neighbour: bool, or (``keep_values``) its int64 labels."""
    if mask.shape[0] == size:
        return mask if keep_values else mask > 0
    out = cv2.resize(mask.astype(np.int16 if keep_values else np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
    return out.astype(np.int64) if keep_values else out > 0
