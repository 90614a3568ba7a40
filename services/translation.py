"""Image translation both ways (paper section 4.1): the photo's colour onto the projection (Ô_c)
and the projection's segmentation onto the photo (P̂_s), with the category's CoCosNet-style model."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from services.models import OnnxModel
from services.preprocess import normalise


@dataclass
class Translation:
    color: np.ndarray  # Ô_c (S, S, 3) uint8: the photo's colour in the projection's layout
    segmentation: np.ndarray  # P̂_s (S, S) uint8 label ids in the photo's layout, 0 = background
    confidence: np.ndarray  # (S, S) float32 probability of the chosen label


def translate(model: OnnxModel, projection_labels: np.ndarray, photo_rgb: np.ndarray, photo_mask: np.ndarray) -> Translation:
    """projection_labels : (S, S) label ids; photo_rgb : (S, S, 3) uint8 framed photo over white."""
    sidecar = model.sidecar
    size, n_classes = int(sidecar["input_size"]), int(sidecar["labels"]["count"])
    labels = cv2.resize(projection_labels, (size, size), interpolation=cv2.INTER_NEAREST)
    rgb = cv2.resize(photo_rgb, (size, size), interpolation=cv2.INTER_AREA)
    mask = cv2.resize(photo_mask.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST) > 0
    onehot = np.eye(n_classes, dtype=np.float32)[np.clip(labels, 0, n_classes - 1)]  # (S, S, L+1)
    outputs = model.run(
        projection_onehot=np.moveaxis(onehot, -1, 0)[None],
        exemplar=normalise(rgb, sidecar)[None],
    )
    color = np.clip((outputs["translated_color"][0] * 0.5 + 0.5) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    probs = outputs["translated_segmentation"][0]  # (L+1, S, S)
    # The photo's own mask says where the object is; P̂_s names its parts.
    foreground = probs[1:].argmax(axis=0).astype(np.uint8) + 1
    segmentation = np.where(mask, foreground, 0).astype(np.uint8)
    confidence = np.take_along_axis(probs, segmentation[None].astype(np.int64), axis=0)[0]
    return Translation(np.ascontiguousarray(np.moveaxis(color, 0, -1)), segmentation, confidence.astype(np.float32))
