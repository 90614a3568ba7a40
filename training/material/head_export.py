"""Export the material head and the shared backbone to ``models/``, with sidecars, golden files and parity.

``models/material.onnx`` takes region descriptors (``tmt.vision.regions.describe_regions``) and
gives ``category_logits``, ``material_logits`` and ``embedding``; its sidecar names the backbone
(``models/material_backbone.onnx``), the material vocabulary, each material's reference colour and
the colour rule's parameters (``services.material_rule``), and the held-out metrics.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from tmt.data.assign import MATERIAL_GROUPS
from tmt.vision.regions import BACKBONE_SIZE, COLOUR_STATS, DETAIL_RANGE
from training.common import OPSET, check_onnx, export_onnx, golden_paths, parity, sidecar_path, write_json
from training.material.backbone import backbone_file_stem
from training.material.head import FeatureSet, load_head

INPUT_NAME = "region"
OUTPUT_NAMES = ("category_logits", "material_logits", "embedding")


FLOOR_ROWS = 30000


def write_floor_table(run_dir: Path, out: Path) -> dict:
    """The evaluation's floors beside the model: a sample of training regions' 6 Lab numbers with their
    materials (the colour nearest neighbour) and the most common category's most common material."""
    train = FeatureSet.load(run_dir / "features_train.npz")
    pick = np.sort(np.random.default_rng(0).choice(len(train), size=min(FLOOR_ROWS, len(train)), replace=False))
    path = out.with_name(out.stem + ".colour_floor.npz")
    np.savez_compressed(path, colour=train.x[pick, -6:].astype(np.float16), material=train.material[pick].astype(np.int16))
    category = int(np.bincount(train.category).argmax())
    most_common = int(np.bincount(train.material[train.category == category]).argmax())
    return {"colour_table": path.name, "colour_rows": len(pick), "most_common_material": most_common}


def _descriptor_entries(features: FeatureSet) -> dict:
    """The sidecar's entries for what the descriptors carry beyond the pooled means and colour
    (features.FeatureConfig): the part groups (``context``), the view's upscaling (``detail``), the maps' spreads
    (``spread``); the service reads each only where the sidecar has it."""
    config = features.meta.get("config", {})
    entries = {
        "context": {"function": "tmt.vision.regions.part_context", "groups": list(MATERIAL_GROUPS)},
        "detail": {"function": "tmt.vision.regions.photo_detail", "range": list(DETAIL_RANGE)},
        "spread": {"function": "tmt.vision.regions.pool_under_masks"},
    }
    return {key: entry for key, entry in entries.items() if config.get(key)}


def _features_seconds(run_dir: Path) -> float | None:
    """Wall time of the descriptor pass (train and test splits), which dominates a run."""
    total = 0.0
    for split in ("train", "test"):
        path = run_dir / f"features_{split}.npz"
        if not path.exists():
            return None
        with np.load(path) as data:
            total += float(json.loads(str(data["meta"])).get("seconds", 0.0))
    return round(total, 1)


def copy_backbone_file(src: Path, dest: Path) -> None:
    """The backbone's ONNX file, golden files and sidecar under ``dest``'s name (its sidecar names them)."""
    golden_in, golden_out = golden_paths(dest)
    for path, target in zip([src, *golden_paths(src)], [dest, golden_in, golden_out]):
        shutil.copy2(path, target)
    sidecar = json.loads(sidecar_path(src).read_text())
    sidecar.update(model=dest.stem, onnx=dest.name)
    sidecar["golden"] = {**sidecar["golden"], "input": golden_in.name, "output": golden_out.name}
    write_json(sidecar_path(dest), sidecar)


def export_head(
    checkpoint: str | Path,
    out: str | Path,
    *,
    run_dir: str | Path,
    metrics: dict | None = None,
    copy_backbone: bool = True,
    floors: bool = True,
) -> dict:
    """``run_dir`` is the ``tmt train material`` directory: features, rule and colours are read from it; the
    frame and backbone input size its descriptors were made at go into the sidecar."""
    import onnx
    import onnxruntime

    from tmt.materials import CATEGORIES, load_library

    started = time.perf_counter()
    out, run_dir = Path(out), Path(run_dir)
    model, ckpt = load_head(checkpoint)
    rule = json.loads((Path(checkpoint).parent / "rule.json").read_text())
    material_lab = np.load(run_dir / "material_lab.npy")
    test = FeatureSet.load(run_dir / "features_test.npz")
    features = test.meta.get("config", {})
    # The run's backbone is always its material_backbone.onnx; in models/ a variant other than the shared one
    # goes under its own name, which the sidecar gives the service.
    backbone = backbone_file_stem(test.backbone)
    size, frame = int(features.get("backbone_size", BACKBONE_SIZE)), int(features.get("frame", 256))
    pick = np.random.default_rng(0).choice(len(test), size=min(64, len(test)), replace=False)
    inputs = test.x[np.sort(pick)].astype(np.float32)
    export_onnx(model, torch.from_numpy(inputs[:1]), out, input_name=INPUT_NAME, output_names=OUTPUT_NAMES)
    check_onnx(out)
    kw = {"input_name": INPUT_NAME, "output_names": OUTPUT_NAMES, "atol": 1e-4, "rtol": 1e-4}
    report = parity(model, out, inputs, **kw)
    parity(model, out, inputs[:1], **kw)
    report["inputs"] = "test-split region descriptors"
    golden_in, golden_out = golden_paths(out)
    golden_x = inputs[:4]
    with torch.no_grad():
        cat, mat, emb = model(torch.from_numpy(golden_x))
    np.save(golden_in, golden_x)
    np.savez(golden_out, category_logits=cat.numpy(), material_logits=mat.numpy(), embedding=emb.numpy())

    backbone_src = run_dir / "material_backbone.onnx"
    if copy_backbone and backbone_src.resolve() != (out.parent / f"{backbone}.onnx").resolve():
        copy_backbone_file(backbone_src, out.parent / f"{backbone}.onnx")

    floor_table = write_floor_table(run_dir, out) if floors else {}  # the evaluation reads the Setting 3 head's
    library = load_library()
    config = ckpt["head_config"]
    sidecar = {
        "format": 2,
        "model": "material_prediction_head",
        "onnx": out.name,
        "opset": OPSET,
        "backbone": backbone,
        "input_size": size,
        # The side of the framed cut-out the regions are read from (services.predict frames the photo at it).
        "frame": frame,
        "input": {"name": INPUT_NAME, "shape": ["batch", config["in_dim"]], "dtype": "float32"},
        "outputs": {
            "category_logits": ["batch", config["n_categories"]],
            "material_logits": ["batch", config["n_materials"]],
            "embedding": ["batch", config["embed_dim"]],
        },
        "descriptor": {
            "function": "tmt.vision.regions.describe_regions",
            "layout": "the backbone's four feature maps (strides 4, 8, 16, 32) averaged under the region's mask "
            "(then each channel's standard deviation there, when the sidecar has `spread`), "
            "the part group's one-hot (when the sidecar has `context`), the photo's detail (when it has `detail`), "
            f"then {', '.join(COLOUR_STATS)} of the region in CIE Lab at the mask's resolution",
            "image": f"the object cut out over white and framed at {frame} px (services.photo.prepare_photo), "
            f"resized to {size} px",
        },
        **_descriptor_entries(test),
        "categories": list(CATEGORIES),
        "materials": {
            "ids": [s.id for s in library.specs],
            "names": [s.name for s in library.specs],
            "categories": [s.category for s in library.specs],
            "lab": np.round(material_lab, 2).tolist(),
        },
        "colour_rule": {"beta": rule["beta"], "sigma": rule["sigma"], "validation": rule["validation"], "function": "services.material_rule.material_scores"},
        "training": {
            "setting": ckpt["train_config"]["setting"],
            "steps": ckpt["train_config"]["steps"],
            "train_s": ckpt.get("train_s"),
            "train_samples": ckpt.get("train_samples"),
            "features_s": _features_seconds(run_dir),
            "config": ckpt["train_config"],
            "head": config,
        },
        "metrics": metrics or {},
        "floors": floor_table,
        "parity": report,
        "golden": {"input": golden_in.name, "output": golden_out.name, "expected_material": mat.argmax(-1).tolist(), "expected_category": cat.argmax(-1).tolist()},
        "library_spec_sha256": library.spec_sha,
        "versions": {"torch": torch.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__},
    }
    sidecar["export_s"] = round(time.perf_counter() - started, 3)
    write_json(sidecar_path(out), sidecar)
    return sidecar
