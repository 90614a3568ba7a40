"""Export a segmentation network to ONNX (``models/segmentation_<category>.onnx``), check it, prove parity
with torch on held-out views, and write its sidecar and golden files (as the other networks do)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from training.common import OPSET, check_onnx, export_onnx, golden_paths, parity, sidecar_path, write_json
from training.pose.dataset import NORM_MEAN, NORM_STD
from training.segmentation.dataset import CUTOUT_FILL, SegmentationSet
from training.segmentation.train import load_model

INPUT_NAME = "image"
OUTPUT_NAMES = ("label_logits",)
PARITY_ATOL = 1e-3
PARITY_RTOL = 1e-3
GOLDEN_STRIDE = 8


def export(checkpoint: str | Path, out: str | Path, data_dir: str | Path | None = None) -> dict:
    model, ckpt = load_model(checkpoint)
    size, out = model.config.input_size, Path(out)
    data_dir = Path(data_dir or ckpt["data"])
    try:
        inputs, _ = SegmentationSet(data_dir, "test", size, limit=2).batch(np.arange(2))
        source = "test split"
    except (FileNotFoundError, KeyError):
        inputs, source = (
            np.random.default_rng(0).standard_normal((2, 3, size, size)).astype(np.float32),
            "random",
        )
    export_onnx(model, torch.from_numpy(inputs), out, input_name=INPUT_NAME, output_names=OUTPUT_NAMES)
    check_onnx(out)
    report = parity(
        model,
        out,
        inputs,
        input_name=INPUT_NAME,
        output_names=OUTPUT_NAMES,
        atol=PARITY_ATOL,
        rtol=PARITY_RTOL,
    )
    # Golden files kept small (the 60 MB budget): one input, its label map and the logits on every
    # GOLDEN_STRIDE-th pixel (full logits would be 2 MB per model).
    golden_in, golden_out = golden_paths(out)
    np.save(golden_in, inputs[:1])
    with torch.no_grad():
        logits = model(torch.from_numpy(inputs[:1])).numpy()
    np.savez_compressed(
        golden_out,
        labels=logits.argmax(axis=1).astype(np.uint8),
        logits_sampled=logits[:, :, ::GOLDEN_STRIDE, ::GOLDEN_STRIDE],
    )
    metrics_path = Path(checkpoint).with_name("metrics.json")
    summary = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    sidecar = {
        "format": 1,
        "model": "segmentation",
        "category": ckpt["category"],
        "onnx": out.name,
        "opset": OPSET,
        "input_size": size,
        "input": {INPUT_NAME: {"shape": ["batch", 3, size, size], "dtype": "float32"}},
        "outputs": {OUTPUT_NAMES[0]: ["batch", model.config.n_classes, size, size]},
        "normalisation": {"mean": list(NORM_MEAN), "std": list(NORM_STD)},
        "preprocessing": {
            "framing": "object_box cut-out over white",
            "fill": CUTOUT_FILL,
            "mean": list(NORM_MEAN),
            "std": list(NORM_STD),
        },
        "labels": {"count": model.config.n_classes, "background": 0},
        "model_config": ckpt["model_config"],
        "training": {
            "config": ckpt["config"],
            "data": str(data_dir),
            "steps": summary.get("steps"),
            "train_seconds": summary.get("wall_s"),
            "train_views": summary.get("train_views"),
        },
        "metrics": summary.get("test_metrics"),
        "parity": {**report, "inputs": source},
        "golden": {
            "input": golden_in.name,
            "output": golden_out.name,
            "logits_stride": GOLDEN_STRIDE,
            "atol": PARITY_ATOL,
            "rtol": PARITY_RTOL,
        },
    }
    write_json(sidecar_path(out), sidecar)
    return sidecar
