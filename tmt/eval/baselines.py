"""The two baselines of the paper's comparison (section 5), both with our material network.

* **PhotoShape** (Park et al. 2018): the shape's projection is aligned to the exemplar's silhouette
  by an image-space deformation (here dense optical flow between the two masks' signed distance
  fields, Farneback), and each part takes the material predicted on its aligned region of the photo.
* **PhotoShape+**: a segmentation network trained here (``models/segmentation_<category>.onnx``, a
  small U-Net standing in for DeepLabv3+) segments the photo; a part whose label the network finds
  takes the material predicted on that segment, every other part its PhotoShape alignment result.
  A second row gives it the pipeline's own segmenter instead (``models/photo_segmentation_<category>``,
  a decoder on the pretrained backbone, closer to DeepLabv3+'s pretrained encoder), so the comparison
  also says what P̂_s adds to a segmentation as good as ours.

Both reuse our pipeline's photo separation, pose and projection (``TransferPipeline.infer``), so
they differ from our method only in how the photo's regions are matched to the parts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.assign import RegionPrediction, assign_parts
from services.models import OnnxModel
from services.photo_alignment import align_parts
from services.photo_segmentation import segment_maps, segment_photo
from services.pipeline import (
    MATERIAL_BACKBONE,
    MIN_REGION_PX,
    Inference,
    TransferPipeline,
)
from services.predict import backbone_maps, predict_regions
from tmt.labels import vocabulary
from tmt.vision.crop import resize_mask, resize_rgb


def _photo_at(inference: Inference) -> tuple[np.ndarray, np.ndarray, int]:
    size = inference.translation.segmentation.shape[0]
    return resize_rgb(inference.prepared.rgb, size), resize_mask(inference.prepared.mask, size), size


@dataclass
class Alignment:
    """PhotoShape's alignment: the aligned part map (photo layout, -1 = background) and the material
    predictions on each part's aligned region, computed once and shared by both baselines."""

    parts: np.ndarray
    by_part: dict[int, list[RegionPrediction]]


def align(pipeline: TransferPipeline, inference: Inference) -> Alignment:
    rgb, mask, size = _photo_at(inference)
    proj_parts = resize_mask(inference.projection.parts + 1, size, keep_values=True) - 1
    aligned = align_parts(proj_parts, mask)
    present = [i for i in range(len(inference.shape.parts)) if (aligned == i).sum() >= MIN_REGION_PX]
    shape = inference.shape
    probs = predict_regions(
        pipeline.model(pipeline.exemplar_predictor), rgb, mask, [aligned == i for i in present],
        category=shape.category, labels=[shape.parts[i].label for i in present], photo=inference.prepared,
    )
    return Alignment(
        aligned, {i: [RegionPrediction(p, int((aligned == i).sum()))] for i, p in zip(present, probs)}
    )


def _assign(inference: Inference, alignment: Alignment, exemplar_regions: dict) -> list[int]:
    shape = inference.shape
    parts = [(p.name, p.label) for p in shape.parts]
    return [a.material_id for a in assign_parts(shape.category, parts, exemplar_regions, alignment.by_part)]


def photoshape(inference: Inference, alignment: Alignment) -> list[int]:
    """Material id per part: each part from its aligned region."""
    return _assign(inference, alignment, {})


def photoshape_plus(pipeline: TransferPipeline, inference: Inference, labels: np.ndarray, alignment: Alignment) -> list[int]:
    """Material id per part from the photo's segmentation ``labels`` (at the translation size)."""
    rgb, mask, _ = _photo_at(inference)
    vocab = vocabulary(inference.shape.category)
    found = [int(v) for v in np.unique(labels) if v and (labels == v).sum() >= MIN_REGION_PX]
    probs = predict_regions(
        pipeline.model(pipeline.exemplar_predictor), rgb, mask, [labels == v for v in found],
        category=inference.shape.category, labels=[vocab.path_of(v) for v in found], photo=inference.prepared,
    )
    regions = {
        vocab.path_of(v): [RegionPrediction(p, int((labels == v).sum()))] for v, p in zip(found, probs)
    }
    return _assign(inference, alignment, regions)


def unet_segmentation(model: OnnxModel, inference: Inference) -> np.ndarray:
    """The PhotoShape+ U-Net's label map of the photo (the DeepLabv3+ stand-in trained from scratch)."""
    _, mask, size = _photo_at(inference)
    return segment_photo(model, inference.prepared.rgb, mask, size)


def pretrained_segmentation(pipeline: TransferPipeline, model: OnnxModel, inference: Inference) -> np.ndarray:
    """The pipeline's own segmenter's label map (a decoder on the pretrained backbone's maps)."""
    _, mask, _ = _photo_at(inference)
    return segment_maps(model, backbone_maps(pipeline.model(MATERIAL_BACKBONE), inference.prepared.rgb), mask)
