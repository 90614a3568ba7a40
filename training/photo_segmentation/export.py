"""Export a part decoder to ONNX (``models/photo_segmentation_<category>.onnx``), prove parity with torch on
held-out maps, and write its sidecar and golden files (as the object-mask head, which also reads the maps)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch

from training.common import OPSET, check_onnx, golden_paths, onnx_session, sidecar_path, write_json
from training.photo_segmentation.maps import MAP_NAMES
from training.photo_segmentation.model import MAP_CHANNELS, ExportedDecoder
from training.photo_segmentation.train import MapSet, load_decoder

OUTPUT_NAME = "label_logits"
PARITY_ATOL = 1e-3
GOLDEN_STRIDE = 8


def _parity(model: ExportedDecoder, path: Path, example: list[np.ndarray]) -> dict:
    with torch.no_grad():
        expected = model(*(torch.from_numpy(e) for e in example)).numpy()
    got = onnx_session(path).run([OUTPUT_NAME], dict(zip(MAP_NAMES, example)))[0]
    diff = float(np.abs(expected - got).max())
    if got.shape != expected.shape or diff > PARITY_ATOL:
        raise AssertionError(f"onnxruntime and torch disagree on the part logits: max abs diff {diff:.3g}")
    return {"atol": PARITY_ATOL, "batch": len(example[0]), "outputs": {OUTPUT_NAME: {"max_abs": diff}}}


def export(checkpoint: str | Path, out: str | Path) -> dict:
    decoder, ckpt = load_decoder(checkpoint)
    model, out = ExportedDecoder(decoder).eval(), Path(out)
    run_dir = Path(checkpoint).parent
    held_out = MapSet(run_dir / "maps-test.npz")
    example = [m[:2].astype(np.float32) for m in held_out.maps]
    out.parent.mkdir(parents=True, exist_ok=True)
    dynamic = {n: {0: "batch"} for n in (*MAP_NAMES, OUTPUT_NAME)}
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the legacy exporter, on purpose (training.common)
        torch.onnx.export(model, tuple(torch.from_numpy(e) for e in example), str(out), input_names=list(MAP_NAMES),
                          output_names=[OUTPUT_NAME], dynamic_axes=dynamic, opset_version=OPSET, dynamo=False)
    check_onnx(out)
    report = _parity(model, out, example)
    golden_in, golden_out = golden_paths(out, ".npz")
    with torch.no_grad():
        logits = model(*(torch.from_numpy(e[:1]) for e in example)).numpy()
    # The maps are float16 on disk (they were computed so); stored so, they take half the space.
    np.savez_compressed(golden_in, **{n: m[:1] for n, m in zip(MAP_NAMES, held_out.maps)})
    np.savez_compressed(golden_out, labels=(logits.argmax(axis=1) + 1).astype(np.uint8),
                        logits_sampled=logits[:, :, ::GOLDEN_STRIDE, ::GOLDEN_STRIDE])
    summary = json.loads((run_dir / "metrics.json").read_text())
    size = decoder.config.output_size
    config = ckpt["config"]
    command = (f"tmt train photo-segmentation --data {ckpt['data']} --out {run_dir} --steps {config['steps']} "
               f"--copies {config['maps']['copies']}")
    sidecar = {
        "format": 1,
        "model": "photo_segmentation",
        "category": ckpt["category"],
        "onnx": out.name,
        "opset": OPSET,
        "backbone": "material_backbone",
        "input_size": 224,
        "inputs": {n: ["batch", c, 224 // s, 224 // s] for n, c, s in zip(MAP_NAMES, MAP_CHANNELS, (4, 8, 16, 32))},
        "framing": "the backbone's maps of the framed photo (services.photo.prepare_photo: the object cut out over white)",
        "outputs": {OUTPUT_NAME: ["batch", decoder.config.n_labels, size, size]},
        "labels": {"count": decoder.config.n_labels, "id_of_channel": "channel index + 1 (the category's label ids)"},
        "model_config": ckpt["model_config"],
        "metrics": summary["test_metrics"],
        "parity": report,
        "golden": {"input": golden_in.name, "output": golden_out.name, "logits_stride": GOLDEN_STRIDE,
                   "atol": PARITY_ATOL, "what": "the backbone maps of one held-out view"},
        "training": {"command": command, "config": ckpt["config"], "data": ckpt["data"], "steps": summary["steps"],
                     "train_s": summary["train_seconds"], "maps_s": summary["maps_seconds"],
                     "train_views": summary["train_views"]},
    }
    write_json(sidecar_path(out), sidecar)
    return sidecar
