"""Export a trained material network to ONNX, check it, prove parity, and write its sidecar and golden files.

For ``models/material.onnx`` this writes::

    models/material.onnx               opset 17, input ``image`` (B, 4, S, S) float32, outputs
                                       ``category_logits`` (B, 5), ``material_logits`` (B, 600), ``embedding`` (B, 128)
    models/material.json               the sidecar: preprocessing, vocabularies, training data and seed, metrics, parity
    models/material.golden_input.npy   (2, 4, S, S) float32 held-out inputs
    models/material.golden_output.npz  torch's outputs for them (the names above)
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from training.common import (
    OPSET,
    check_onnx,
    export_onnx,
    golden_paths,
    latency,
    parity,
    sidecar_path,
    write_json,
)
from training.material.dataset import CROP_FILL, CUTOUT_FILL, NORM_MEAN, NORM_STD, MaterialDataset
from training.material.train import TrainConfig, load_model

INPUT_NAME = "image"
OUTPUT_NAMES = ("category_logits", "material_logits", "embedding")
PARITY_ATOL = 1e-4
PARITY_RTOL = 1e-4
SIDECAR_FORMAT = 1


class _Exported(nn.Module):
    """A tuple of the three outputs in OUTPUT_NAMES order."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor):
        return self.net(image)


def held_out_inputs(
    config: TrainConfig, data_dir: Path | None, count: int, seed: int
) -> tuple[np.ndarray, str]:
    """Up to ``count`` test-split inputs (train split if the test split is empty); random ones without data."""
    size = config.model.input_size
    if data_dir is not None and (data_dir / "split.json").exists():
        for split in ("test", "train"):
            ds = MaterialDataset(
                data_dir,
                split,
                input_size=size,
                min_part_pixels=config.min_part_pixels,
                padding=config.padding,
            )
            if len(ds):
                idx = np.random.default_rng(seed).permutation(len(ds))[:count]
                x, _, _ = ds.batch(np.sort(idx))
                return x.numpy(), f"{split} split of {data_dir}"
    rng = np.random.default_rng(seed)
    return rng.standard_normal((count, config.model.in_channels, size, size)).astype(
        np.float32
    ), "random normal"


def _data_manifest(data_dir: Path | None) -> dict | None:
    if data_dir is None or not (data_dir / "manifest.json").exists():
        return None
    return json.loads((data_dir / "manifest.json").read_text())


def export(
    checkpoint: str | Path,
    out: str | Path,
    *,
    data_dir: str | Path | None = None,
    parity_batch: int = 8,
    measure_latency: bool = False,
) -> dict:
    """Export ``checkpoint`` (a ``model.pt``) to ``out``; returns the sidecar (plus ``latency`` when measured).

    Raises AssertionError if onnxruntime and torch differ by more than
    ``PARITY_ATOL + PARITY_RTOL * |torch|`` on any output, and onnx's checker errors on an invalid model.
    """
    started = time.perf_counter()
    out = Path(out)
    net, ckpt = load_model(checkpoint)
    config = TrainConfig.from_dict(ckpt["train_config"])
    summary = ckpt.get("summary") or {}
    if data_dir is None and summary.get("data_dir"):
        data_dir = summary["data_dir"]
    data_dir = Path(data_dir) if data_dir is not None else None
    module = _Exported(net).eval()

    inputs, inputs_from = held_out_inputs(config, data_dir, max(parity_batch, 2), config.seed)
    export_onnx(module, torch.from_numpy(inputs[:1]), out, input_name=INPUT_NAME, output_names=OUTPUT_NAMES)
    check_onnx(out)
    kw = {"input_name": INPUT_NAME, "output_names": OUTPUT_NAMES, "atol": PARITY_ATOL, "rtol": PARITY_RTOL}
    report = parity(module, out, inputs, **kw)
    parity(module, out, inputs[:1], **kw)  # batch 1 too: the batch axis really is dynamic
    report["inputs"] = inputs_from

    golden_in, golden_out = golden_paths(out)
    golden_x = inputs[:2]
    with torch.no_grad():
        cat, mat, emb = module(torch.from_numpy(golden_x))
    np.save(golden_in, golden_x)
    np.savez(golden_out, category_logits=cat.numpy(), material_logits=mat.numpy(), embedding=emb.numpy())

    from tmt.materials import CATEGORIES

    materials = ckpt.get("materials")
    if materials is None:
        from tmt.materials import load_library
        from training.material.train import material_vocabulary

        materials = material_vocabulary(load_library())
    size = config.model.input_size
    import onnx
    import onnxruntime

    sidecar = {
        "format": SIDECAR_FORMAT,
        "model": "material_prediction",
        "onnx": out.name,
        "opset": OPSET,
        "input": {
            "name": INPUT_NAME,
            "shape": ["batch", config.model.in_channels, size, size],
            "dtype": "float32",
        },
        "outputs": {
            "category_logits": ["batch", config.model.n_categories],
            "material_logits": ["batch", config.model.n_materials],
            "embedding": ["batch", config.model.embed_dim],
        },
        "input_size": size,
        "channel_order": ["R", "G", "B", "part_mask"],
        "layout": "NCHW",
        "normalisation": {
            "mean": list(NORM_MEAN),
            "std": list(NORM_STD),
            "formula": "x = (v / 255 - mean) / std per channel; RGB v in 0..255 (sRGB), mask v = 255 inside the part, 0 outside",
        },
        "preprocessing": {
            "cutout": f"RGBA cut-outs are composited over ({CUTOUT_FILL}, {CUTOUT_FILL}, {CUTOUT_FILL}) first",
            "crop": (
                f"tmt.vision.crop.object_box: a square around the object mask's bounding box, its side "
                f"max(w, h) / (1 - 2 * {config.padding}), centred on the box; pixels outside the image are {CROP_FILL}"
            ),
            "resize": "RGB with cv2 INTER_AREA when shrinking, INTER_LINEAR when enlarging; the mask with nearest",
            "padding": config.padding,
            "crop_margin": config.padding,
            "crop_fill": CROP_FILL,
            "cutout_fill": CUTOUT_FILL,
            "function": "training.material.dataset.prepare_input",
        },
        "categories": list(CATEGORIES),
        "materials": materials,
        "training": {
            "setting": config.setting,
            "loss": summary.get("setting_loss"),
            "steps": summary.get("steps"),
            "train_s": summary.get("train_s"),
            "seed": config.seed,
            "data_dir": str(data_dir) if data_dir is not None else None,
            "data_manifest": _data_manifest(data_dir),
            "train_samples": summary.get("train_samples"),
            "test_samples": summary.get("test_samples"),
            "config": ckpt["train_config"],
        },
        "metrics": {"test": summary.get("test_metrics")},
        "parity": report,
        "golden": {
            "input": golden_in.name,
            "output": golden_out.name,
            "expected_material": mat.argmax(-1).tolist(),
            "expected_category": cat.argmax(-1).tolist(),
        },
        "library_spec_sha256": ckpt.get("library_spec_sha256"),
        "versions": {
            "torch": torch.__version__,
            "onnx": onnx.__version__,
            "onnxruntime": onnxruntime.__version__,
        },
        "export_s": None,
    }
    sidecar["export_s"] = round(time.perf_counter() - started, 3)
    write_json(sidecar_path(out), sidecar)
    if measure_latency:
        return {
            **sidecar,
            "latency": [
                latency(module, out, inputs[:1], input_name=INPUT_NAME),
                latency(module, out, inputs, input_name=INPUT_NAME),
            ],
        }
    return sidecar
