"""Material predictions for image regions with the material network (paper section 4.2)."""

from __future__ import annotations

import numpy as np

from services.models import OnnxModel
from services.preprocess import framed, normalise
from tmt.vision.crop import crop_resize, object_box

BATCH = 32


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def predict_regions(model: OnnxModel, rgb: np.ndarray, object_mask: np.ndarray, region_masks: list[np.ndarray]) -> np.ndarray:
    """Material probabilities for each region of one image.

    rgb : (S, S, 3) uint8, object_mask : (S, S) bool, region_masks : R masks (S, S) bool.
    Returns (R, n_materials) float32 probabilities: the material head's softmax times the category
    head's probability of each material's category, renormalised. The category head is the more
    reliable of the two (held-out: category accuracy 53 % from the material head's argmax, 65 % with the
    product; material accuracy 2.3 % -> 3.3 %; measured with the committed model on the test split by
    ``python -m training.material.compare_rules data/chair data/table data/bed``).
    """
    if not region_masks:
        return np.zeros((0, len(model.sidecar["materials"]["ids"])), np.float32)
    # One framing for the whole object, then one input per region with its mask channel.
    stacked = np.stack([object_mask, *region_masks], axis=-1).astype(np.uint8)  # (S, S, 1 + R)
    crop_rgb, _ = framed(rgb, object_mask, model.sidecar)
    prep = model.sidecar.get("preprocessing", {})
    box = object_box(object_mask, prep.get("crop_margin", prep.get("padding")))
    size = int(model.sidecar["input_size"])
    masks = crop_resize(stacked, box, size, nearest=True).reshape(size, size, -1)[..., 1:]
    inputs = np.stack([normalise(crop_rgb, model.sidecar, masks[..., r]) for r in range(masks.shape[-1])])
    categories = model.sidecar["categories"]
    material_category = np.array([categories.index(c) for c in model.sidecar["materials"]["categories"]])
    probs = []
    for start in range(0, len(inputs), BATCH):
        out = model.run(image=inputs[start : start + BATCH])
        p_material = _softmax(out["material_logits"].astype(np.float64))  # (B, M)
        p_category = _softmax(out["category_logits"].astype(np.float64))  # (B, 5)
        joint = p_material * p_category[:, material_category]
        probs.append(joint / joint.sum(axis=1, keepdims=True))
    return np.concatenate(probs).astype(np.float32)
