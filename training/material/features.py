"""Region descriptors of a ``tmt data build`` split, computed once with the frozen backbone.

Each view goes the way a user's photo goes through the service: camera-like degradation
(``photo_aug``), separation from its background (the service's own GrabCut step for a share of
the views, so its errors are in the data too), the cut-out over white framed at 256 px, then
regions at the translation's 128 px: each whole part, and the pieces where a SLIC superpixel
meets a part (what ``services.oversegment.material_regions`` hands the predictor at inference).
Several degraded copies of every view are drawn, so each library material is seen many times.

The backbone runs in onnxruntime from the exported ONNX file, so the training descriptors are
the very numbers the worker computes.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import cv2
import numpy as np

from services.oversegment import material_regions, superpixels
from services.photo import Photo, PreparedPhoto, prepare_photo
from services.segment import separate_background
from tmt.materials import CATEGORIES
from tmt.vision.crop import crop_resize
from tmt.vision.regions import BACKBONE_SIZE, describe_regions, mask_weights, part_context, photo_detail
from training.material.photo_aug import SMALL_PHOTOS, photo_degrade

FRAME = 256  # services.pipeline.FRAME: the default frame
REGION_SIZE = 128  # the translation network's size, where the pipeline's regions live
MIN_PART_PX = 12
TUNED_INPUT = 2  # the backbone output the fine-tuned stage starts from (stride 16, after block 10)
TUNED_GRID = (BACKBONE_SIZE // 32,) * 2  # the stride-32 map's grid


@dataclass(frozen=True)
class FeatureConfig:
    copies: int = 2  # degraded copies per view
    degrade: float = 1.0  # photo_degrade strength (0: the clean render)
    separate_share: float = 0.4  # share of background views whose mask comes from separate_background
    pieces_per_label: int = 2
    # Share of whole-part regions also read a second time misplaced, as P̂_s and the pose misplace a label on the
    # photo (a bed's thin bars partly on its mattress, legs on the floor around them): the part's mask shifted and
    # widened into what surrounds it on the object, the part keeping at least half of it (0: none, no draw).
    misplaced: float = 0.0
    context: bool = True  # each region's part group in its descriptor (tmt.vision.regions.part_context)
    keep_maps: bool = False  # also keep each image's stride-16 map and its regions' stride-32 weights (finetune.py)
    # The framed cut-out's side and the backbone's input side. Texture is what tells one library material of a
    # category from the next: renders at 512 px framed at 512 and read at 448 carry it, at 256 / 224 it is mostly
    # gone (docs/ablations.md, session 21).
    frame: int = FRAME
    backbone_size: int = BACKBONE_SIZE
    # Most real photos users send are small (a web image's object is often 100-250 px wide), so the 512 px frame
    # meets them upscaled 2-5x; the share of training views shrunk first, and the smallest scale (photo_aug).
    small_photos: tuple[float, float] = SMALL_PHOTOS
    # Share of training views lit by two coloured lights (photo_aug.coloured_light): the category should not
    # follow the light's colour.
    coloured_lights: float = 0.0
    # Each region's descriptor also says how much its view was upscaled (tmt.vision.regions.photo_detail): the
    # shrunk views' factor times the object's box over the frame, as the pipeline computes it for a real photo.
    detail: bool = False
    # The ImageNet backbone the descriptors are read with (training.material.backbone.VARIANTS): a head on another
    # than the shared lite0 reads the photo through its own file in models/.
    backbone: str = "lite0"
    # Each pooled map's spread under the region beside its mean (tmt.vision.regions.pool_under_masks).
    spread: bool = False
    seed: int = 0


def read_view(shape_dir: Path, stem: str):
    image = cv2.imread(str(shape_dir / f"{stem}_color.png"), cv2.IMREAD_UNCHANGED)
    label = cv2.imread(str(shape_dir / f"{stem}_label.png"), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(shape_dir / f"{stem}_mask.png"), cv2.IMREAD_UNCHANGED)
    if image is None or label is None or mask is None:
        return None
    if image.ndim == 3 and image.shape[2] == 4:
        rgba = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
        return rgba[..., :3].copy(), rgba[..., 3].copy(), label, mask > 0
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB), None, label, mask > 0


def label_materials(assignment: dict) -> dict[int, int]:
    """label id -> material id, for the label ids whose parts all share one material."""
    by_label: dict[int, set[int]] = {}
    for part in assignment.values():
        by_label.setdefault(int(part["label_id"]), set()).add(int(part["material_id"]))
    return {k: next(iter(v)) for k, v in by_label.items() if len(v) == 1}


def label_paths(assignment: dict) -> dict[int, str]:
    """label id -> its PartNet label path (``chair/chair_back/back_connector``)."""
    return {int(part["label_id"]): part["label"] for part in assignment.values()}


def photo_like_view(
    rgb, alpha, true_mask, rng, degrade: float, separate_share: float, frame: int = FRAME, small=SMALL_PHOTOS,
    coloured_lights: float = 0.0,
) -> tuple[PreparedPhoto, float]:
    """A view as the service would get it as a photo: degraded like a camera's, cut out with its alpha, its true
    mask or, for ``separate_share`` of the views over a background, the service's colour separation; framed.
    Also returns the view's detail (``photo_detail``): the object's box in the pixels the small-photo shrink left."""
    rgb, applied = photo_degrade(rgb, rng, degrade, small, coloured_lights)
    mask = true_mask if alpha is None else alpha > 127
    if alpha is None and rng.random() < separate_share:
        estimated = separate_background(rgb)
        if 0.01 <= estimated.mean() <= 0.97:
            mask = estimated
    prepared = prepare_photo(Photo(rgb, alpha, "render"), mask, frame)
    return prepared, photo_detail(prepared.box.side * applied.get("downscale", 1.0), frame)


def misplace(mask: np.ndarray, object_mask: np.ndarray, rng: np.random.Generator, keep: float = 0.5) -> np.ndarray | None:
    """``mask`` shifted by up to a fifth of its box's side on each axis (at least 2 px) and widened by 0-2 px, within
    ``object_mask``; None when the part would be under ``keep`` of the result or the result under ``MIN_PART_PX``."""
    ys, xs = np.nonzero(mask)
    reach_y, reach_x = (max(2, int(0.2 * (np.ptp(v) + 1))) for v in (ys, xs))
    dy, dx = int(rng.integers(-reach_y, reach_y + 1)), int(rng.integers(-reach_x, reach_x + 1))
    moved = np.zeros_like(mask)
    h, w = mask.shape
    moved[max(dy, 0) : h + min(dy, 0), max(dx, 0) : w + min(dx, 0)] = mask[max(-dy, 0) : h - max(dy, 0), max(-dx, 0) : w - max(dx, 0)]
    grow = int(rng.integers(0, 3))
    if grow:
        moved = cv2.dilate(moved.astype(np.uint8), np.ones((2 * grow + 1,) * 2, np.uint8)) > 0
    moved &= object_mask
    area = int(moved.sum())
    if area < MIN_PART_PX or (moved & mask).sum() < keep * area:
        return None
    return moved


def view_regions(rgb, alpha, label, true_mask, label_material, rng, config: FeatureConfig):
    """One degraded copy of a view -> (framed RGB at ``config.frame``, its object mask, (R, 128, 128) masks,
    material ids, kinds, label ids, the view's detail)."""
    prepared, detail = photo_like_view(
        rgb, alpha, true_mask, rng, config.degrade, config.separate_share, config.frame, config.small_photos,
        config.coloured_lights,
    )
    labels = crop_resize(label, prepared.box, REGION_SIZE, nearest=True)
    small_mask = cv2.resize(prepared.mask.astype(np.uint8), (REGION_SIZE,) * 2, interpolation=cv2.INTER_NEAREST) > 0
    labels = np.where(small_mask, labels, 0)
    small = cv2.resize(prepared.rgb, (REGION_SIZE,) * 2, interpolation=cv2.INTER_AREA)
    masks, materials, kinds, region_labels = [], [], [], []
    ids, counts = np.unique(labels[labels > 0], return_counts=True)
    for label_id, count in zip(ids.tolist(), counts.tolist()):
        if count >= MIN_PART_PX and label_id in label_material:
            masks.append(labels == label_id)
            materials.append(label_material[label_id])
            kinds.append(0)
            region_labels.append(label_id)
    if config.misplaced > 0:
        for mask, material, label_id in list(zip(masks, materials, region_labels)):
            if rng.random() < config.misplaced:
                moved = misplace(mask, small_mask, rng)
                if moved is not None:
                    masks.append(moved)
                    materials.append(material)
                    kinds.append(1)
                    region_labels.append(label_id)
    segments = superpixels(small, small_mask)
    for region in material_regions(segments, labels, per_label=config.pieces_per_label):
        if region.label_id in label_material and region.area < (labels == region.label_id).sum():
            masks.append(region.mask)
            materials.append(label_material[region.label_id])
            kinds.append(1)
            region_labels.append(region.label_id)
    return prepared.rgb, prepared.mask, masks, materials, kinds, region_labels, detail


_SESSION = None


def backbone_session(backbone_path: str):
    global _SESSION
    if _SESSION is None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        _SESSION = ort.InferenceSession(backbone_path, options, providers=["CPUExecutionProvider"])
    return _SESSION


def shape_features(job: tuple[str, str, int, dict]) -> dict:
    """All copies of all views of one shape directory."""
    shape_dir, backbone_path, shape_index, config_dict = job
    config = FeatureConfig(**config_dict)
    shape_dir = Path(shape_dir)
    session = backbone_session(backbone_path)
    kept: list[np.ndarray] = []

    def run(x):
        outputs = session.run(None, {"image": x})
        if config.keep_maps:
            kept.append(outputs[TUNED_INPUT][0].astype(np.float16))
        return outputs

    assignment = json.loads((shape_dir / "assignment.json").read_text())
    label_material, paths = label_materials(assignment), label_paths(assignment)
    rng = np.random.default_rng([config.seed, shape_index])
    rows, materials, kinds, images, weights = [], [], [], [], []
    for color_path in sorted(shape_dir.glob("*_color.png")):
        view = read_view(shape_dir, color_path.name[: -len("_color.png")])
        if view is None or not view[3].any():
            continue
        for _ in range(config.copies):
            framed, object_mask, masks, mats, kind, region_labels, detail = view_regions(*view, label_material, rng, config)
            if masks:
                context = None
                if config.context:
                    names = [paths[i] for i in region_labels]
                    context = part_context(names[0].split("/")[0], names)
                rows.append(
                    describe_regions(
                        run, framed, np.stack(masks), context, object_mask, config.backbone_size,
                        detail if config.detail else None, config.spread,
                    )
                )
                materials += mats
                kinds += kind
                if config.keep_maps:
                    images += [len(kept) - 1] * len(masks)
                    weights.append(mask_weights(np.stack(masks), *TUNED_GRID).astype(np.float16))
    if not rows:
        return {"x": np.zeros((0, 0), np.float16), "material": [], "kind": [], "shape": shape_index}
    out = {"x": np.concatenate(rows).astype(np.float16), "material": materials, "kind": kinds, "shape": shape_index}
    if config.keep_maps:
        out.update(maps=np.stack(kept), image=images, weights=np.concatenate(weights))
    return out


def build_features(
    data_dirs: list[str | Path],
    split: str,
    backbone_path: str | Path,
    out: str | Path,
    config: FeatureConfig | None = None,
    *,
    workers: int = 2,
    log=print,
) -> Path:
    """Descriptors of ``split`` of every build directory -> ``out`` (.npz); kept when already there."""
    config = config or FeatureConfig()
    out = Path(out)
    if out.exists():
        return out
    from tmt.materials import load_library

    categories = [CATEGORIES.index(s.category) for s in load_library().specs]
    shape_dirs = []
    for directory in map(Path, data_dirs):
        split_ids = json.loads((directory / "split.json").read_text())[split]
        shape_dirs += [directory / sid for sid in sorted(split_ids)]
    jobs = [(str(d), str(backbone_path), i, asdict(config)) for i, d in enumerate(shape_dirs)]
    started = time.perf_counter()
    xs, materials, kinds, shapes = [], [], [], []
    maps, images, weights = [], [], []  # config.keep_maps only
    n_maps = 0
    ctx = get_context("fork")
    with ctx.Pool(workers) as pool:
        for n, result in enumerate(pool.imap(shape_features, jobs, chunksize=4), 1):
            if len(result["material"]):
                xs.append(result["x"])
                materials += result["material"]
                kinds += result["kind"]
                shapes += [result["shape"]] * len(result["material"])
                if config.keep_maps:
                    images += [i + n_maps for i in result["image"]]
                    maps.append(result["maps"])
                    n_maps += len(result["maps"])
                    weights.append(result["weights"])
            if n % 100 == 0:
                log(f"features {split}: {n}/{len(jobs)} shapes, {len(materials)} regions, {time.perf_counter() - started:.0f} s")
    material = np.asarray(materials, np.int64)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.npz")
    np.savez(
        tmp,
        x=np.concatenate(xs),
        material=material,
        category=np.asarray(categories, np.int64)[material],
        kind=np.asarray(kinds, np.int8),
        shape=np.asarray(shapes, np.int32),
        **({"maps": np.concatenate(maps), "image": np.asarray(images, np.int32), "weights": np.concatenate(weights)} if config.keep_maps else {}),
        meta=json.dumps({"config": asdict(config), "split": split, "data_dirs": [str(d) for d in data_dirs],
                         "shapes": len(jobs), "seconds": round(time.perf_counter() - started, 1)}),
    )
    os.replace(tmp, out)
    log(f"features {split}: {len(material)} regions from {len(jobs)} shapes in {time.perf_counter() - started:.0f} s -> {out}")
    return out
