"""Over-segmentation of the photo intersected with P̂_s (paper section 4.3): material regions.

The translated segmentation is coarse at part boundaries; superpixels follow the photo's
own edges, so each (superpixel, label) piece is one material more often than a raw label
region is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage.segmentation import slic


@dataclass
class Region:
    label_id: int
    mask: np.ndarray  # (S, S) bool
    area: int


def superpixels(rgb: np.ndarray, mask: np.ndarray, n_segments: int = 120) -> np.ndarray:
    """(S, S) int32 superpixel ids inside ``mask`` (SLIC in Lab), -1 outside."""
    if not mask.any():
        return np.full(mask.shape, -1, np.int32)
    segments = slic(rgb, n_segments=n_segments, compactness=12.0, start_label=0, mask=mask, channel_axis=-1)
    return np.where(mask, segments, -1).astype(np.int32)


def material_regions(segments: np.ndarray, labels: np.ndarray, *, min_area: int = 24, per_label: int = 4) -> list[Region]:
    """Pieces where a superpixel meets a label of P̂_s: the largest ``per_label`` per label."""
    valid = (segments >= 0) & (labels > 0)
    keys = segments.astype(np.int64) * 256 + labels
    ids, counts = np.unique(keys[valid], return_counts=True)
    by_label: dict[int, list[tuple[int, int]]] = {}
    for key, count in zip(ids.tolist(), counts.tolist()):
        if count >= min_area:
            by_label.setdefault(key % 256, []).append((count, key))
    regions = []
    for label_id, pieces in sorted(by_label.items()):
        for count, key in sorted(pieces, reverse=True)[:per_label]:
            regions.append(Region(label_id, keys == key, count))
    # A label whose every piece is small still counts as present: use its whole area.
    for label_id in np.unique(labels[labels > 0]).tolist():
        if label_id not in by_label:
            whole = labels == label_id
            if whole.sum() >= min_area // 3:
                regions.append(Region(int(label_id), whole, int(whole.sum())))
    return regions
