"""Legs read off the photo's silhouette, where the translated segmentation misses them.

P̂_s comes from a network that works at 128 px: a sofa's metal legs, two or three pixels wide in the
framed photo, come out as a few stray pixels at the body's edge or not at all. The leg parts then
read the photo where they lie at the estimated pose, which is the body (a fabric leg) or the floor
when the pose is off. The silhouette itself shows them: thin pieces of the object mask that hang
below the body. Those pixels get the shape's leg label, so the legs read their own pixels.
"""

from __future__ import annotations

import cv2
import numpy as np

from tmt.eval.groups import part_group
from tmt.labels import vocabulary

# A piece thinner than this share of the object's larger side is a leg, not a body.
LEG_WIDTH_SHARE = 0.045
# A leg reaches the object's bottom (within this share of its height) and starts below its top third.
BOTTOM_SHARE = 0.12
TOP_SHARE = 0.3
BASE_GROUPS = {"chair": "chair_base", "table": "table_base", "bed": "bed_frame"}


def thin_legs(mask: np.ndarray) -> np.ndarray:
    """The pieces of ``mask`` ((H, W) bool) too thin to be a body that hang to its bottom -> (H, W) bool."""
    ys, xs = np.nonzero(mask)
    if not len(ys):
        return np.zeros_like(mask, bool)
    top, bottom = ys.min(), ys.max()
    height, width = bottom - top + 1, xs.max() - xs.min() + 1
    k = max(3, int(LEG_WIDTH_SHARE * max(height, width) + 0.5) | 1)  # odd, so the opening is centred
    m = mask.astype(np.uint8)
    body = cv2.morphologyEx(m, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    thin = m & (1 - cv2.dilate(body, np.ones((3, 3), np.uint8)))
    count, pieces, stats, _ = cv2.connectedComponentsWithStats(thin, connectivity=8)
    legs = np.zeros(mask.shape, bool)
    for i in range(1, count):
        y0, h = stats[i, cv2.CC_STAT_TOP], stats[i, cv2.CC_STAT_HEIGHT]
        reaches_bottom = y0 + h - 1 >= bottom - BOTTOM_SHARE * height
        if reaches_bottom and y0 >= top + TOP_SHARE * height and h >= 3:
            legs |= pieces == i
    return legs


def _is_base(category: str, label: str) -> bool:
    return part_group(category, label) == BASE_GROUPS[category]


def leg_label(category: str, labels: list[str]) -> str | None:
    """The label of the shape's legs: a base-group label naming a leg, else None."""
    return next((lab for lab in labels if _is_base(category, lab) and lab.rsplit("/", 1)[-1] == "leg"), None)


def with_silhouette_legs(
    segmentation: np.ndarray, mask: np.ndarray, category: str, labels: list[str], *, legs_only: bool = False
) -> np.ndarray:
    """P̂_s ((S, S) label ids) with the silhouette's legs given the shape's leg label where P̂_s had put
    a label of another group there. ``mask``: the framed photo's object mask (any square size).
    ``legs_only``: where legs are found, the leg label is taken off every other pixel (left unlabelled): for
    the photo's segmentation, whose stride-4 grid paints a sofa's bottom band as its legs."""
    label = leg_label(category, labels)
    if label is None:
        return segmentation
    size = segmentation.shape[0]
    legs = thin_legs(mask)
    if not legs.any():
        return segmentation
    # At the segmentation's size a leg may be under a pixel wide: keep any cell it covers a third of.
    cover = cv2.resize(legs.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA) > 0.33
    vocab = vocabulary(category)
    base_ids = [i for i in np.unique(segmentation[cover]).tolist() if i > 0 and _is_base(category, vocab.path_of(i))]
    on_base = np.isin(segmentation, base_ids)
    out = segmentation.copy()
    out[cover & ~on_base] = vocab.id_of(label)
    if legs_only:
        out[~cover & (out == vocab.id_of(label))] = 0
    return out
