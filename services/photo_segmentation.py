"""The photo's own part segmentation, read straight off the framed photo.

P̂_s carries the labels over from the projection through the translation's correspondence, so it follows
the shape's layout; a segmentation of the photo follows the photo's look. They fail differently, so the
pipeline gives each label a vote from both. The pipeline's segmenter is a decoder on the material
backbone's maps (``models/photo_segmentation_<category>.onnx``, ``training.photo_segmentation``), which
it computes anyway; the PhotoShape+ baseline's is a small U-Net on the photo
(``models/segmentation_<category>.onnx``).
"""

from __future__ import annotations

import cv2
import numpy as np

from services.models import OnnxModel
from services.preprocess import normalise
from tmt.labels import vocabulary


def segmentation_model_name(category: str) -> str:
    """The pipeline's segmenter of a category."""
    return f"photo_segmentation_{category}"


def segment_maps(model: OnnxModel, maps: dict[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
    """(S, S) uint8 label ids from the backbone's maps of the framed photo (0 off ``mask``, (S, S) bool)."""
    logits = model.run(**{name: maps[name] for name in model.input_names})["label_logits"][0]  # (L, s, s)
    labels = (logits.argmax(axis=0) + 1).astype(np.uint8)
    size = mask.shape[0]
    if labels.shape[0] != size:
        labels = cv2.resize(labels, (size, size), interpolation=cv2.INTER_NEAREST)
    return np.where(mask, labels, 0).astype(np.uint8)


def segment_photo(model: OnnxModel, rgb: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    """The U-Net's (size, size) uint8 label ids of the framed photo ``rgb`` (0 off the object; ``mask`` at ``size``)."""
    s = int(model.sidecar["input_size"])
    x = normalise(cv2.resize(rgb, (s, s), interpolation=cv2.INTER_AREA), model.sidecar)
    logits = model.run(image=x[None])["label_logits"][0]  # (L+1, s, s)
    labels = (logits[1:].argmax(axis=0) + 1).astype(np.uint8)
    labels = cv2.resize(labels, (size, size), interpolation=cv2.INTER_NEAREST)
    return np.where(mask, labels, 0).astype(np.uint8)


def label_segments(labels: np.ndarray, min_px: int) -> list[tuple[int, np.ndarray]]:
    """(label id, mask) for each label the segmentation puts on at least ``min_px`` pixels."""
    return [(int(v), labels == v) for v in np.unique(labels) if v and (labels == v).sum() >= min_px]


def nearest_shape_label(path: str, shape_labels: list[str]) -> str | None:
    """The shape's label a segment of ``path`` stands for: ``path`` itself, else the one shape label that shares
    the longest stretch of it beyond the part group (a photo's ``chair_seat/seat_surface/seat_single_surface`` on a
    shape's ``chair_seat/seat_surface``, say); None when no shape label shares more than the group or several share
    it equally.

    The segmenter knows the category's whole vocabulary and the shape uses a few of its labels, so a segment
    kept only on an exact match would drop most of a real chair's back on a shape built another way.
    """
    if path in shape_labels:
        return path
    steps = path.split("/")

    def shared(label: str) -> int:
        n = 0
        for a, b in zip(steps, label.split("/")):
            if a != b:
                break
            n += 1
        return n

    depth = {label: shared(label) for label in shape_labels}
    best = max(depth.values(), default=0)
    # The part group alone (chair/chair_back) is not enough: a photo's padded back on a shape whose only back
    # label is a frame bar (or a photo's legs on casters) would make the frame read the cushion.
    if best < 3:
        return None
    closest = [label for label, d in depth.items() if d == best]
    return closest[0] if len(closest) == 1 else None


def to_shape_labels(segmentation: np.ndarray, category: str, shape_labels: list[str]) -> np.ndarray:
    """The segmenter's label map with each label replaced by the shape label it stands for (0 where none)."""
    vocab = vocabulary(category)
    labels = sorted(set(shape_labels))
    out = np.zeros_like(segmentation)
    for value in np.unique(segmentation):
        if value:
            label = nearest_shape_label(vocab.path_of(int(value)), labels)
            if label is not None:
                out[segmentation == value] = vocab.id_of(label)
    return out
