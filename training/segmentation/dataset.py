"""Segmentation samples from one ``tmt data build`` directory: the framed cut-out over white and its labels.

The framing is the pipeline's (``services.photo.prepare_photo``): the object's mask cuts the photo
out over white, the crop is :func:`tmt.vision.crop.object_box` and the labels are resized with
nearest neighbour. Every view is loaded into memory once (a build of 900 shapes x 3 views at 96 px is
about 100 MB).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from tmt.vision.crop import crop_resize, object_box
from training.pose.dataset import normalise, read_color

CUTOUT_FILL = 255


def frame(rgb: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    """(h, w, 3) uint8 photo and its object mask -> (size, size, 3) uint8 framed cut-out over white."""
    mask = mask > 0
    cutout = np.where(mask[..., None], rgb, CUTOUT_FILL).astype(np.uint8)
    return crop_resize(cutout, object_box(mask), size, fill=CUTOUT_FILL)


def frame_labels(labels: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    return crop_resize(labels, object_box(mask > 0), size, nearest=True)


class SegmentationSet:
    """All views of one split: ``images`` (N, S, S, 3) uint8, ``labels`` (N, S, S) uint8."""

    def __init__(self, data_dir: str | Path, split: str, size: int, limit: int | None = None) -> None:
        data_dir = Path(data_dir)
        ids = json.loads((data_dir / "split.json").read_text())[split][:limit]
        images, labels = [], []
        for shape_id in ids:
            for color_path in sorted((data_dir / shape_id).glob("*_color.png")):
                view = color_path.name.split("_")[0]
                label = cv2.imread(str(data_dir / shape_id / f"{view}_label.png"), cv2.IMREAD_UNCHANGED)
                mask = label > 0
                if not mask.any():
                    continue
                images.append(frame(read_color(color_path), mask, size))
                labels.append(frame_labels(label, mask, size))
        if not images:
            raise FileNotFoundError(f"no views in the {split} split of {data_dir}")
        self.images, self.labels = np.stack(images), np.stack(labels)

    def __len__(self) -> int:
        return len(self.images)

    def batch(
        self, indices: np.ndarray, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Network inputs (B, 3, S, S) float32 and labels (B, S, S) int64; with ``rng``, flips and colour jitter."""
        images = self.images[indices].astype(np.float32)
        labels = self.labels[indices].astype(np.int64)
        if rng is not None:
            flip = rng.random(len(indices)) < 0.5
            images[flip], labels[flip] = images[flip, :, ::-1], labels[flip, :, ::-1]
            gain = rng.uniform(0.75, 1.25, (len(indices), 1, 1, 3)).astype(np.float32)
            background = (labels == 0)[..., None]  # the white surround stays white, as at inference
            images = np.where(background, images, np.clip(images * gain, 0, 255))
        return normalise(images.astype(np.uint8)), np.ascontiguousarray(labels)


def segmentation_metrics(predicted: np.ndarray, truth: np.ndarray, n_classes: int) -> dict:
    """Pixel accuracy over the object's pixels and mean IoU over the labels present in either map."""
    object_px = truth > 0
    accuracy = float((predicted[object_px] == truth[object_px]).mean()) if object_px.any() else 0.0
    ious = []
    for c in range(1, n_classes):
        p, t = predicted == c, truth == c
        union = (p | t).sum()
        if union:
            ious.append((p & t).sum() / union)
    return {"pixel_accuracy": round(accuracy, 4), "mean_iou": round(float(np.mean(ious)) if ious else 0.0, 4)}
