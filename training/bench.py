"""``tmt bench models``: per-model inference latency, onnxruntime against torch eager.

Runs every committed ONNX model (``models/``) and, where its training run's checkpoint is
present (``runs/<name>/model.pt``, made by ``make models``), the same network in torch, at
batch 1 and a typical batch, one thread each, on the model's golden input.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np

from training.common import median_seconds  # torch too: `tmt bench models` needs the training extra

RUNS = {  # model stem -> (training run holding model.pt, module with load_model; None: onnxruntime only)
    "pose": ("pose", "training.pose.train"),
    "material_backbone": (None, None),  # the pretrained EfficientNet-Lite0, no checkpoint of ours
    "material": ("material/setting3", "training.material.head"),
    "material_projection": ("material-pairs/projection", "training.material.head"),
    "translation_chair": ("translation-chair", "training.translation.train"),
    "translation_table": ("translation-table", "training.translation.train"),
    "translation_bed": ("translation-bed", "training.translation.train"),
}


def _inputs(models_dir: Path, name: str, sidecar: dict, batch: int, input_name: str) -> dict[str, np.ndarray]:
    data = np.load(models_dir / sidecar["golden"]["input"])
    if name.startswith("translation"):
        n = sidecar["labels"]["count"]
        feeds = {
            "projection_onehot": np.moveaxis(np.eye(n, dtype=np.float32)[data["projection_labels"]], -1, 1),
            "exemplar": data["exemplar"],
        }
    else:
        feeds = {input_name: data}
    return {k: np.repeat(v[:1], batch, axis=0).astype(np.float32) for k, v in feeds.items()}


def bench_models(models_dir: str | Path = "models", runs_dir: str | Path = "runs", batch: int = 8, repeats: int = 10) -> dict:
    import onnxruntime as ort

    models_dir, runs_dir = Path(models_dir), Path(runs_dir)
    figures: dict = {}
    for name, (run, module_name) in RUNS.items():
        sidecar = json.loads((models_dir / f"{name}.json").read_text())
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        session = ort.InferenceSession(str(models_dir / f"{name}.onnx"), options, providers=["CPUExecutionProvider"])
        torch_model = None
        checkpoint = runs_dir / run / "model.pt" if run else None
        if checkpoint is not None and checkpoint.exists():
            import torch

            torch.set_num_threads(1)
            torch_model, _ = importlib.import_module(module_name).load_model(checkpoint)
        row = {}
        for b in (1, batch):
            feeds = _inputs(models_dir, name, sidecar, b, session.get_inputs()[0].name)
            run_ort = lambda s=session, f=feeds: s.run(None, f)
            entry = {"onnxruntime_ms": round(median_seconds(run_ort, repeats) * 1000, 2)}
            if torch_model is not None:
                import torch

                args = [torch.from_numpy(v) for v in feeds.values()]
                with torch.no_grad():
                    run_torch = lambda m=torch_model, a=args: m(*a)
                    entry["torch_ms"] = round(median_seconds(run_torch, repeats) * 1000, 2)
                entry["speedup"] = round(entry["torch_ms"] / entry["onnxruntime_ms"], 2)
            row[f"batch_{b}"] = entry
        figures[name] = row
        print(f"{name:18s} " + "  ".join(f"b{k[6:]}: {v}" for k, v in row.items()))
    return figures
