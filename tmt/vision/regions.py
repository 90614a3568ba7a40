"""Region descriptors for material prediction: backbone features pooled under each region's mask, plus colour.

The material network (issue 13) runs an ImageNet-pretrained backbone once per image and pools its
feature maps from several depths under every region's mask: the shallow maps carry texture (wood
grain, weave, brushed metal), the deep map carries what the object is. The region's own colour
statistics in CIE Lab go beside them, since colour is what tells one library material from the
next and what the user sees first. Training and inference both build descriptors here, so they
cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from tmt.data.assign import MATERIAL_GROUPS, material_group
from tmt.vision.crop import resize_mask

BACKBONE_SIZE = 224
BACKBONE_MEAN = 0.5  # EfficientNet-Lite's own normalisation: (rgb / 255 - 0.5) / 0.5
BACKBONE_STD = 0.5
COLOUR_STATS = ("L_mean", "a_mean", "b_mean", "L_std", "a_std", "b_std")
REGION_LAB = slice(-6, -3)  # the region's mean Lab colour: the colour statistics are always last
DETAIL_RANGE = (1 / 8, 1.0)  # source pixels per framed pixel, clipped: above 1 the frame is a downscale, sharp


# The channels of each ImageNet backbone's four pooled maps, shallow to deep (training.material.backbone.VARIANTS):
# lite0 is the backbone every model shares, lite2 a wider and deeper one a material head may read instead.
BACKBONE_CHANNELS = {"lite0": (24, 40, 112, 320), "lite2": (24, 48, 120, 352)}


@dataclass(frozen=True)
class DescriptorLayout:
    """Where each block sits in a region descriptor, from the channels of the backbone's four maps (shallow to
    deep): the pooled maps first, then the part context when there is one, the detail when asked, the colour last."""

    channels: tuple[int, ...] = BACKBONE_CHANNELS["lite0"]
    spread: bool = False  # each map's spread under the mask follows the four means (``pool_under_masks``)

    @classmethod
    def of(cls, backbone: str, spread: bool = False) -> DescriptorLayout:
        return cls(BACKBONE_CHANNELS[backbone], spread)

    @property
    def pooled(self) -> int:
        return sum(self.channels) * (2 if self.spread else 1)

    @property
    def texture(self) -> slice:
        """The two shallow maps' columns (strides 4 and 8): fine texture."""
        return slice(0, self.channels[0] + self.channels[1])

    @property
    def context(self) -> slice:
        """The part group's one-hot, when a descriptor has one."""
        return slice(self.pooled, self.pooled + len(MATERIAL_GROUPS))

    def carries_context(self, n_columns: int) -> bool:
        """Whether descriptors of ``n_columns`` have the context: without it they are shorter than its end plus
        the 6 colour statistics."""
        return n_columns >= self.context.stop + 6


LITE0 = DescriptorLayout()  # the layout of the shared backbone's descriptors
POOLED_CHANNELS, TEXTURE, CONTEXT = LITE0.pooled, LITE0.texture, LITE0.context


def backbone_input(rgb: np.ndarray, size: int = BACKBONE_SIZE) -> np.ndarray:
    """(S, S, 3) uint8 RGB -> (1, 3, size, size) float32 in [-1, 1]."""
    if rgb.shape[0] != size:
        interp = cv2.INTER_AREA if rgb.shape[0] > size else cv2.INTER_LINEAR
        rgb = cv2.resize(rgb, (size, size), interpolation=interp)
    x = (rgb.astype(np.float32) / 255.0 - BACKBONE_MEAN) / BACKBONE_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 sRGB -> float32 CIE Lab (D65; L in 0..100)."""
    flat = rgb.reshape(-1, 1, 3).astype(np.float32) / 255.0
    return cv2.cvtColor(flat, cv2.COLOR_RGB2LAB).reshape(rgb.shape)


def colour_stats(rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Lab mean and standard deviation under each mask: (H, H, 3) uint8, (R, S, S) bool -> (R, 6) float32.

    S divides H: each mask pixel stands for the k x k block of image pixels a nearest-neighbour upsampling gives
    it (k = H / S), so the masks are never upsampled (24 regions at 512 px were 24 passes over 262k pixels).
    An empty mask gets zeros.
    """
    moments = _block_moments(to_lab(rgb), None, masks.shape[1])
    weights = masks.reshape(len(masks), -1).astype(np.float64)
    return _stats_from_sums(weights @ moments)


def _block_moments(lab: np.ndarray, keep: np.ndarray | None, cells: int) -> np.ndarray:
    """(cells * cells, 7) float64: per block of an (H, H, 3) Lab image, the count of pixels kept, their Lab sum
    and their Lab² sum."""
    size = lab.shape[0]
    if size % cells:
        raise ValueError(f"masks of {cells} px do not tile an image of {size} px")
    count = np.ones((size, size), np.float32) if keep is None else keep.astype(np.float32)
    kept = lab if keep is None else lab * count[..., None]
    planes = [count, kept, kept * lab]  # count is 0 or 1: kept * lab is lab² counted
    if cells != size:  # an area resize by a whole factor is the block mean; times k² the block sum
        planes = [cv2.resize(p, (cells, cells), interpolation=cv2.INTER_AREA) * (size // cells) ** 2 for p in planes]
    return np.concatenate([p.reshape(cells * cells, -1) for p in planes], axis=1).astype(np.float64)


def _stats_from_sums(sums: np.ndarray) -> np.ndarray:
    """(R, 7) count, Lab sum, Lab² sum -> (R, 6) float32 Lab mean and std (zeros where the count is 0)."""
    out = np.zeros((len(sums), 6), np.float32)
    n = sums[:, 0]
    some = n > 0
    mean = sums[some, 1:4] / n[some, None]
    out[some, :3] = mean
    out[some, 3:] = np.sqrt(np.maximum(sums[some, 4:7] / n[some, None] - mean * mean, 0.0))
    return out


def pool_under_masks(feature_maps: Sequence[np.ndarray], masks: np.ndarray, spread: bool = False) -> np.ndarray:
    """Mask-weighted mean of each (C, h, w) map for each (S, S) mask: -> (R, sum C) float32; with ``spread``
    each channel's weighted standard deviation under the mask follows the means: -> (R, 2 sum C).

    A mask is area-averaged down to each map's grid, so a part a few pixels wide still weighs on the
    cells it touches instead of vanishing. The mean says how much of each filter's pattern a region has, the
    spread how evenly: a smooth leather and a creased one, a plain weave and a crushed velvet, can share means.
    """
    means, spreads = [], []
    for fmap in feature_maps:
        c, h, w = fmap.shape
        flat = fmap.reshape(c, -1).astype(np.float32, copy=False)
        weights = mask_weights(masks, h, w).T
        # (C, hw) @ (hw, R) reads both operands along their rows; the transposed product took up to 40x longer.
        mean = (flat @ weights).T
        means.append(mean)
        if spread:
            spreads.append(np.sqrt(np.maximum(((flat * flat) @ weights).T - mean * mean, 0.0)))
    return np.concatenate(means + spreads, axis=1).astype(np.float32)


def mask_weights(masks: np.ndarray, h: int, w: int) -> np.ndarray:
    """(R, S, S) masks -> (R, h * w) pooling weights on an (h, w) grid: area-averaged, each row summing to 1."""
    masks = masks.astype(np.float32)
    if masks.shape[1:] != (h, w):
        masks = np.stack([cv2.resize(m, (w, h), interpolation=cv2.INTER_AREA) for m in masks])
    weights = masks.reshape(len(masks), -1)
    return weights / np.maximum(weights.sum(1, keepdims=True), 1e-6)


def part_context(category: str, labels: Sequence[str | None]) -> np.ndarray:
    """(R, len(MATERIAL_GROUPS)) one-hot of each region's material group (all zeros for an unknown label).

    Pooled features lose where a region sits in the object; the part label the translated segmentation
    (or the projection) gives it says whether it is a seat cushion or a leg, which real furniture's
    materials follow (fabric or leather cushions, wood or metal legs).
    """
    out = np.zeros((len(labels), len(MATERIAL_GROUPS)), np.float32)
    for i, label in enumerate(labels):
        if label:
            out[i, MATERIAL_GROUPS.index(f"{category}/{material_group(category, label)}")] = 1.0
    return out


def region_colours(rgb: np.ndarray, masks: np.ndarray, object_mask: np.ndarray | None = None) -> np.ndarray:
    """Lab mean and std of each region on the object's own pixels, at the image's full resolution.

    Regions live at the translation's size (128 px) and the framed image has twice that: each region pixel
    stands for its block of image pixels, of which the object mask's are counted, so a thin leg's colour is the
    leg's pixels, not the leg averaged down with the white around it. A region with no object pixel keeps its own.
    """
    size, cells = rgb.shape[0], masks.shape[1]
    if size % cells:  # the masks do not tile the image: bring them to its size
        masks, cells = np.stack([resize_mask(m, size) for m in masks]), size
    weights = masks.reshape(len(masks), -1).astype(np.float64)
    lab = to_lab(rgb)
    own = weights @ _block_moments(lab, None, cells)
    if object_mask is None:
        return _stats_from_sums(own)
    kept = weights @ _block_moments(lab, resize_mask(object_mask, size), cells)
    return _stats_from_sums(np.where(kept[:, :1] > 0, kept, own))


def photo_detail(source_side: float, frame: int) -> float:
    """log2 of the source pixels behind each pixel of the frame, in [-3, 0]: how much the framed photo is upscaled.

    A web photo's object is often 100-250 px across, so the 512 px frame meets it upscaled 2-5x and without the
    fine texture (weave, grain) that tells fabric from leather at full size. Told the factor, a head can learn
    when the texture's absence means nothing (docs/ablations.md, session 27).
    """
    return float(np.log2(np.clip(source_side / frame, *DETAIL_RANGE)))


def describe_regions(
    run_backbone: Callable[[np.ndarray], Sequence[np.ndarray]],
    rgb: np.ndarray,
    masks: np.ndarray | Sequence[np.ndarray],
    context: np.ndarray | None = None,
    object_mask: np.ndarray | None = None,
    size: int = BACKBONE_SIZE,
    detail: float | None = None,
    spread: bool = False,
) -> np.ndarray:
    """Descriptors of the regions of one image: pooled backbone features (their spreads too with ``spread``,
    ``pool_under_masks``), the part context when given
    (``part_context``), the image's detail when given (``photo_detail``), then the 6 colour statistics (always
    last; ``region_colours``).

    run_backbone : (1, 3, size, size) -> feature maps (1, C_k, h_k, w_k), shallow to deep.
    rgb : (H, H, 3) uint8, the object cut out over white (any size: the backbone sees it at ``size`` px).
    masks : R masks (S, S) bool, S need not be H; the colour statistics are taken at H.
    object_mask : the object's mask (any square size), which the colour statistics keep to.
    Returns (R, sum C_k [x 2] [+ groups] [+ 1] + 6) float32.
    """
    masks = np.asarray(masks, bool)
    if len(masks) == 0:
        return np.zeros((0, 0), np.float32)
    maps = [m[0] for m in run_backbone(backbone_input(rgb, size))]
    parts = [pool_under_masks(maps, masks, spread), *([] if context is None else [context])]
    if detail is not None:
        parts.append(np.full((len(masks), 1), detail, np.float32))
    parts.append(region_colours(rgb, masks, object_mask))
    return np.concatenate(parts, axis=1).astype(np.float32)
