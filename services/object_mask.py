"""The learned object mask: which pixels of a photo are the piece of furniture.

The colour separation in ``services.segment`` reads the photo's border as background. On product
shots that is right and pixel-exact; in a room (a striped rug, a grey sofa on a grey floor, other
furniture beside it) it cuts the object into fragments. The object-mask network
(``models/object_mask.onnx``) reads the material backbone's feature maps of the whole photo,
letterboxed to the backbone's square, and gives each cell of the stride-4 grid the probability that
it is the object. ImageNet features know a sofa from a rug; the head learned which one is the
photo's subject from our renders set into drawn rooms (``training/object_mask``).

The network's grid is coarse (56 cells across), so its probabilities seed GrabCut at the photo's
working size, which puts the edges and thin legs back on the photo's own colours.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from services.models import OnnxModel
from services.segment import (
    HOLE_SHARE,
    _fill_holes,
    _full_size,
    _keep_main_components,
    _working_copy,
    grabcut_seeded,
)
from tmt.vision.regions import BACKBONE_SIZE, backbone_input

OBJECT_MASK = "object_mask"
PAD_VALUE = 127  # the letterbox's bars: mid grey, as in training
# GrabCut decides only where the probability is between these: below UNSURE_BELOW is background,
# between them probable background, then probable object up to 0.5, object above.
UNSURE_BELOW = 0.1
UNSURE_MIDDLE = 0.3

Objectness = Callable[[np.ndarray], np.ndarray]


def letterbox(rgb: np.ndarray, size: int = BACKBONE_SIZE) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The photo scaled to fit a ``size`` square, centred on grey bars.

    Returns the (size, size, 3) uint8 square and the photo's box in it, (x0, y0, width, height).
    """
    h, w = rgb.shape[:2]
    scale = size / max(h, w)
    sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    square = np.full((size, size, 3), PAD_VALUE, np.uint8)
    x0, y0 = (size - sw) // 2, (size - sh) // 2
    square[y0 : y0 + sh, x0 : x0 + sw] = cv2.resize(rgb, (sw, sh), interpolation=interp)
    return square, (x0, y0, sw, sh)


def unletterbox(grid: np.ndarray, box: tuple[int, int, int, int], h: int, w: int, size: int = BACKBONE_SIZE) -> np.ndarray:
    """A (g, g) map over the letterboxed square back over the (h, w) photo (bilinear)."""
    full = cv2.resize(grid.astype(np.float32), (size, size), interpolation=cv2.INTER_LINEAR)
    x0, y0, sw, sh = box
    return cv2.resize(full[y0 : y0 + sh, x0 : x0 + sw], (w, h), interpolation=cv2.INTER_LINEAR)


def objectness(backbone: OnnxModel, head: OnnxModel) -> Objectness:
    """``rgb (h, w, 3) uint8 -> (h, w) float32`` probability of the object, from the two models."""

    def run(rgb: np.ndarray) -> np.ndarray:
        square, box = letterbox(rgb)
        features = backbone.run(**{backbone.input_names[0]: backbone_input(square)})
        logits = head.run(**{name: features[name] for name in head.input_names})["logits"][0, 0]
        probability = 1.0 / (1.0 + np.exp(-logits))
        return unletterbox(probability, box, *rgb.shape[:2])

    return run


def separate_learned(rgb: np.ndarray, probability: np.ndarray) -> np.ndarray:
    """The object's mask from the network's probability, widened by GrabCut on the photo's colours.

    Where the network says object (above 0.5) it stays object: on real rooms GrabCut, free to remove
    pixels, cut holes in sofas whose colour is the wall's. Only the band it is unsure of (0.1 to 0.5)
    is left to GrabCut, which gives back edges and thin legs the 56-cell grid blurs away.

    rgb : (h, w, 3) uint8; probability : float32 over the photo, at its size or the working copy's
    -> (h, w) bool.
    """
    h, w = rgb.shape[:2]
    small = _working_copy(rgb)
    sh, sw = small.shape[:2]
    p = probability if probability.shape == (sh, sw) else cv2.resize(probability, (sw, sh), interpolation=cv2.INTER_AREA)
    if not (p > 0.5).any():
        return np.zeros((h, w), bool)
    seeds = np.full((sh, sw), cv2.GC_BGD, np.uint8)
    seeds[p > UNSURE_BELOW] = cv2.GC_PR_BGD
    seeds[p > UNSURE_MIDDLE] = cv2.GC_PR_FGD
    seeds[p > 0.5] = cv2.GC_FGD
    mask = grabcut_seeded(small, seeds)
    return _full_size(_fill_holes(_keep_main_components(mask), HOLE_SHARE), h, w)
