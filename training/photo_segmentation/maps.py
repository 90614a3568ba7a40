"""The pretrained backbone's feature maps of a ``tmt data build`` split, with each view's part labels.

Each view goes the way a user's photo goes through the service, as for the material network's
descriptors (``training.material.features``): camera-like degradation, separation from its background
(the service's colour separation for a share of the views), the cut-out over white framed at 256 px,
then the material backbone (``models/material_backbone.onnx``, onnxruntime) on it. The pipeline runs
that backbone once per photo already, so the segmentation decoder reads the very maps the material
head pools. Maps are kept in float16 (about 0.3 MB per view copy).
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

from tmt.vision.crop import crop_resize
from tmt.vision.regions import backbone_input
from training.material.features import backbone_session, photo_like_view, read_view

MAP_NAMES = ("features_s4", "features_s8", "features_s16", "features_s32")


@dataclass(frozen=True)
class MapConfig:
    copies: int = 2  # degraded copies per view
    degrade: float = 1.0  # photo_degrade strength
    separate_share: float = 0.4  # share of background views whose mask comes from separate_background
    label_size: int = 112  # labels are kept at this size (the decoder's output, upsampled twice)
    seed: int = 0


def view_copy(rgb, alpha, label, true_mask, rng, config: MapConfig):
    """One degraded copy of a view -> (framed 256 px RGB, its (label_size,)^2 labels, 0 off the object)."""
    prepared, _ = photo_like_view(rgb, alpha, true_mask, rng, config.degrade, config.separate_share)
    size = config.label_size
    labels = crop_resize(label, prepared.box, size, nearest=True)
    on_object = cv2.resize(prepared.mask.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST) > 0
    return prepared.rgb, np.where(on_object, labels, 0).astype(np.uint8)


def shape_maps(job: tuple[str, str, int, dict]) -> dict:
    """Every copy of every view of one shape directory: maps (4 float16 arrays) and labels."""
    shape_dir, backbone_path, shape_index, config_dict = job
    config = MapConfig(**config_dict)
    session = backbone_session(backbone_path)
    rng = np.random.default_rng([config.seed, shape_index])
    maps: list[list[np.ndarray]] = [[] for _ in MAP_NAMES]
    labels = []
    for color_path in sorted(Path(shape_dir).glob("*_color.png")):
        view = read_view(Path(shape_dir), color_path.name[: -len("_color.png")])
        if view is None or not view[3].any():
            continue
        for _ in range(config.copies):
            framed, view_labels = view_copy(*view, rng, config)
            if not view_labels.any():
                continue
            outputs = dict(zip([o.name for o in session.get_outputs()], session.run(None, {"image": backbone_input(framed)})))
            for i, name in enumerate(MAP_NAMES):
                maps[i].append(outputs[name][0].astype(np.float16))
            labels.append(view_labels)
    return {"maps": maps, "labels": labels}


def build_maps(
    data_dir: str | Path, split: str, backbone_path: str | Path, out: str | Path,
    config: MapConfig | None = None, *, workers: int = 2, limit: int | None = None, log=print,
) -> Path:
    """Maps and labels of ``split`` of one category's build -> ``out`` (.npz); kept when already there."""
    config = config or MapConfig()
    out = Path(out)
    if out.exists():
        return out
    data_dir = Path(data_dir)
    ids = sorted(json.loads((data_dir / "split.json").read_text())[split])[:limit]
    jobs = [(str(data_dir / sid), str(backbone_path), i, asdict(config)) for i, sid in enumerate(ids)]
    started = time.perf_counter()
    maps: list[list[np.ndarray]] = [[] for _ in MAP_NAMES]
    labels: list[np.ndarray] = []
    with get_context("fork").Pool(workers) as pool:
        for n, result in enumerate(pool.imap(shape_maps, jobs, chunksize=4), 1):
            for i in range(len(MAP_NAMES)):
                maps[i] += result["maps"][i]
            labels += result["labels"]
            if n % 100 == 0:
                log(f"maps {split}: {n}/{len(jobs)} shapes, {len(labels)} views, {time.perf_counter() - started:.0f} s")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.npz")
    np.savez(
        tmp, **{name: np.stack(m) for name, m in zip(MAP_NAMES, maps)}, labels=np.stack(labels),
        meta=json.dumps({"config": asdict(config), "split": split, "data_dir": str(data_dir), "shapes": len(jobs),
                         "seconds": round(time.perf_counter() - started, 1)}),
    )
    os.replace(tmp, out)
    log(f"maps {split}: {len(labels)} views from {len(jobs)} shapes in {time.perf_counter() - started:.0f} s -> {out}")
    return out
