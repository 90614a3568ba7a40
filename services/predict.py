"""Material predictions for image regions (paper section 4.2): shared backbone, region head, colour rule.

The backbone (``models/material_backbone.onnx``, pretrained EfficientNet-Lite0) runs once per
image; each region's descriptor is its features pooled under its mask plus its Lab colour
(``tmt.vision.regions``); the head gives category and material logits; ``services.material_rule``
turns them and the region's colour into one probability per library material.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.material_rule import material_scores
from services.models import MODELS_DIR, OnnxModel, load_model
from services.photo import PreparedPhoto
from tmt.vision.regions import (
    BACKBONE_SIZE,
    REGION_LAB,
    backbone_input,
    describe_regions,
    part_context,
    photo_detail,
)

_BACKBONES: dict[Path, OnnxModel] = {}
_HEAD_ARRAYS: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # head sha256 -> its sidecar's arrays


def backbone_for(model: OnnxModel) -> OnnxModel:
    """The backbone a head's sidecar names: beside the head, else in ``models/`` (loaded once)."""
    name = model.sidecar["backbone"]
    directory = model.path.parent if (model.path.parent / f"{name}.onnx").is_file() else MODELS_DIR
    key = (directory / f"{name}.onnx").resolve()
    if key not in _BACKBONES:
        _BACKBONES[key] = load_model(name, directory)
    return _BACKBONES[key]


def backbone_maps(backbone: OnnxModel, rgb: np.ndarray, size: int = BACKBONE_SIZE) -> dict[str, np.ndarray]:
    """The backbone's feature maps of one framed image read at ``size`` px, shallow to deep (name -> (1, C, h, w))."""
    return backbone.run(image=backbone_input(rgb, size))


def input_size(head: OnnxModel) -> int:
    """The side a head's backbone maps are read at (the shared backbone takes any multiple of 32)."""
    return int(head.sidecar.get("input_size", BACKBONE_SIZE))


def head_frame(model: OnnxModel) -> int | None:
    """The side of the framed photo a head's regions are read from (None: whatever image it is given)."""
    return model.sidecar.get("frame")


def region_descriptors(
    backbone: OnnxModel,
    rgb: np.ndarray,
    region_masks: list[np.ndarray],
    context: np.ndarray | None = None,
    object_mask: np.ndarray | None = None,
    maps: dict[str, np.ndarray] | None = None,
    size: int = BACKBONE_SIZE,
    detail: float | None = None,
    spread: bool = False,
) -> np.ndarray:
    """``maps``: the backbone's maps of ``rgb`` when already computed (``backbone_maps``); ``size``: the side the
    backbone reads ``rgb`` at (the head's ``input_size``); ``detail``: for heads that take it (``head_detail``);
    ``spread``: for heads that read the maps' spreads too (their sidecar's ``spread``)."""
    run = (lambda x: list(maps.values())) if maps is not None else (lambda x: list(backbone.run(image=x).values()))
    return describe_regions(run, rgb, np.stack(region_masks), context, object_mask, size, detail, spread)


def head_arrays(model: OnnxModel) -> tuple[np.ndarray, np.ndarray]:
    """(M,) category index and (M, 3) reference Lab of each library material, read once per head file."""
    if model.sha256 not in _HEAD_ARRAYS:
        materials, categories = model.sidecar["materials"], model.sidecar["categories"]
        _HEAD_ARRAYS[model.sha256] = (
            np.array([categories.index(c) for c in materials["categories"]]),
            np.asarray(materials["lab"], np.float32),
        )
    return _HEAD_ARRAYS[model.sha256]


def head_context(model: OnnxModel, category: str | None, labels: list[str | None] | None, count: int):
    """The part context a head was trained with (its sidecar's ``context``), else None."""
    if "context" not in model.sidecar:
        return None
    if category is None or labels is None:
        labels = [None] * count  # unknown parts: all-zero context
    return part_context(category or "", labels)


def head_detail(model: OnnxModel, source_side: float) -> float | None:
    """The photo's detail for a head trained with it (its sidecar's ``detail``), else None. ``source_side``: the
    side, in the photo's own pixels, of the square the object was framed from (``PreparedPhoto.box``)."""
    if "detail" not in model.sidecar:
        return None
    return photo_detail(source_side, head_frame(model) or BACKBONE_SIZE)


def head_spread(model: OnnxModel) -> bool:
    """Whether a head reads each pooled map's spread beside its mean (its sidecar's ``spread``)."""
    return "spread" in model.sidecar


def predict_regions(
    model: OnnxModel,
    rgb: np.ndarray,
    object_mask: np.ndarray | None,
    region_masks: list[np.ndarray],
    *,
    backbone: OnnxModel | None = None,
    colour_rule: bool = True,
    category: str | None = None,
    labels: list[str | None] | None = None,
    maps: dict[str, np.ndarray] | None = None,
    photo: PreparedPhoto | None = None,
) -> np.ndarray:
    """Material probabilities for each region of one image.

    rgb : (H, H, 3) uint8, the object cut out over white and framed (any size; the photo at 256 px
    keeps more texture than at the regions' size). region_masks : R masks (S, S) bool.
    ``object_mask`` (any square size; None: the regions alone) bounds the regions' colour statistics to
    the object's pixels; pass it at the image's size, where thin parts still have pixels of their own.
    ``labels``: each region's PartNet label path in ``category`` (None where unknown), for heads
    trained with the part context. ``maps``: the backbone's maps of ``rgb``, when already computed.
    ``photo``: the framed photo ``rgb`` is, which gives the head its own frame (``head_frame``) when that is
    another size (the regions' masks and ``maps`` are then read at that frame; ``maps`` must be of it).
    Returns (R, n_materials) float32.
    """
    n_materials = len(model.sidecar["materials"]["ids"])
    if not region_masks:
        return np.zeros((0, n_materials), np.float32)
    frame = head_frame(model)
    if photo is not None and frame is not None and frame != rgb.shape[0]:
        rgb, object_mask = photo.framed(frame)
    context = head_context(model, category, labels, len(region_masks))
    # Without the photo, the image given is all there is to know of its resolution.
    detail = head_detail(model, photo.box.side if photo is not None else rgb.shape[0])
    descriptors = region_descriptors(
        backbone or backbone_for(model), rgb, region_masks, context, object_mask, maps, input_size(model), detail,
        head_spread(model),
    )
    out = model.run(region=descriptors)
    material_category, material_lab = head_arrays(model)
    rule = model.sidecar["colour_rule"]
    return material_scores(
        out["category_logits"],
        out["material_logits"],
        material_category,
        descriptors[:, REGION_LAB],
        material_lab,
        beta=rule["beta"] if colour_rule else 1.0,
        sigma=rule["sigma"] if colour_rule else None,
    )
