"""Train the part decoder of one category on its backbone maps (cross-entropy on the object's pixels, AdamW).

A run directory holds the maps (``maps-train.npz``, ``maps-test.npz``; built once, kept), ``train.log``,
``checkpoints/last.pt`` (resumed from), ``model.pt`` and ``metrics.json`` (held-out pixel accuracy and mean
IoU on the build's test split, shapes never trained on, at 112 px).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from tmt.data.build import build_category
from tmt.labels import vocabulary
from training.common import (
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.loop import LoopPlan, run_scheduled
from training.photo_segmentation.maps import MAP_NAMES, MapConfig, build_maps
from training.photo_segmentation.model import DecoderConfig, PartDecoder
from training.segmentation.dataset import segmentation_metrics


@dataclass(frozen=True)
class TrainConfig:
    model: DecoderConfig = field(default_factory=DecoderConfig)
    maps: MapConfig = field(default_factory=lambda: MapConfig(copies=3))
    steps: int = 2500
    batch_size: int = 16
    lr: float = 3e-3
    weight_decay: float = 1e-4
    checkpoint_every: int = 250
    log_every: int = 100
    threads: int | None = 2
    workers: int = 2
    seed: int = 0
    train_limit: int | None = None  # shapes (smoke runs)

    def to_dict(self) -> dict:
        return asdict(self)


class MapSet:
    """One split's maps (float16, in memory) and labels (N, 112, 112) uint8."""

    def __init__(self, path: Path) -> None:
        data = np.load(path)
        self.maps = [data[name] for name in MAP_NAMES]
        self.labels = data["labels"]

    def __len__(self) -> int:
        return len(self.labels)

    def batch(self, indices: np.ndarray, stride: int = 1) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Decoder inputs and targets (label id - 1; -1 off the object, ignored), the targets every ``stride``-th pixel."""
        inputs = [torch.from_numpy(m[indices].astype(np.float32)) for m in self.maps]
        labels = self.labels[indices, stride // 2 :: stride, stride // 2 :: stride]
        return inputs, torch.from_numpy(labels.astype(np.int64) - 1)


def logits_at_labels(model: PartDecoder, inputs: list[torch.Tensor], size: int) -> torch.Tensor:
    return F.interpolate(model(*inputs), size=(size, size), mode="bilinear", align_corners=False)


def evaluate(model: PartDecoder, data: MapSet, n_labels: int, batch: int = 64) -> dict:
    model.eval()
    predicted = []
    size = data.labels.shape[-1]
    with torch.no_grad():
        for start in range(0, len(data), batch):
            inputs, _ = data.batch(np.arange(start, min(start + batch, len(data))))
            predicted.append(logits_at_labels(model, inputs, size).argmax(1).numpy() + 1)
    # Off the object is the object mask's call, not the decoder's: only the object's pixels are scored.
    predicted = np.where(data.labels > 0, np.concatenate(predicted), 0)
    metrics = segmentation_metrics(predicted, data.labels, n_labels + 1)
    metrics["views"] = len(data)
    return metrics


def train(
    config: TrainConfig, data_dir: str | Path, out_dir: str | Path, backbone: str | Path, log=None, stop_at: int | None = None
) -> dict | None:
    """Build the maps (once), then train (or resume) into ``out_dir``. ``stop_at``: checkpoint and return None
    at that step, as an interrupted run would (the tests resume from there)."""
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    category = build_category(data_dir)
    n_labels = len(vocabulary(category))
    model_config = DecoderConfig(**{**config.model.to_dict(), "n_labels": n_labels})
    emit = start_run(out_dir, config.threads, config.seed, log)
    say = lambda text: emit({"maps": text})
    test_config = MapConfig(**{**asdict(config.maps), "copies": 1, "seed": config.maps.seed + 1})
    train_path = build_maps(data_dir, "train", backbone, out_dir / "maps-train.npz", config.maps,
                            workers=config.workers, limit=config.train_limit, log=say)
    test_path = build_maps(data_dir, "test", backbone, out_dir / "maps-test.npz", test_config,
                           workers=config.workers, limit=config.train_limit, log=say)
    maps_seconds = sum(json.loads(str(np.load(p)["meta"]))["seconds"] for p in (train_path, test_path))
    train_set, test_set = MapSet(train_path), MapSet(test_path)
    model = PartDecoder(model_config)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.lr, total_steps=config.steps)
    last = out_dir / "checkpoints" / "last.pt"
    # The loss is taken at the decoder's own stride-4 grid (labels sampled, not the logits upsampled): a step
    # costs a third as much, and the held-out metrics are still measured at the labels' full size.
    stride = train_set.labels.shape[-1] // train_set.maps[0].shape[-1]
    train_started = time.perf_counter()

    def batch_loss(step: int) -> torch.Tensor:
        rng = np.random.default_rng([config.seed, step])  # a step's batch depends only on seed and step
        inputs, target = train_set.batch(rng.integers(0, len(train_set), config.batch_size), stride)
        return F.cross_entropy(model(*inputs), target, ignore_index=-1)

    plan = LoopPlan(config.steps, config.log_every, config.checkpoint_every, stop_at=stop_at)
    step = run_scheduled(model, optimiser, schedule, last, plan, batch_loss, emit=emit)
    if step is None:
        return None
    metrics = evaluate(model, test_set, n_labels)
    save_checkpoint(out_dir / "model.pt", {
        "model": model.state_dict(), "model_config": model_config.to_dict(), "category": category,
        "config": config.to_dict(), "data": str(data_dir),
    })
    summary = {
        "category": category, "steps": step, "test_metrics": metrics, "train_views": len(train_set),
        "maps_seconds": round(maps_seconds, 1), "train_seconds": round(time.perf_counter() - train_started, 1),
    }
    write_json(out_dir / "metrics.json", summary)
    emit({"done": True, **{f"test_{k}": v for k, v in metrics.items()}})
    return summary


def load_decoder(path: str | Path) -> tuple[PartDecoder, dict]:
    ckpt = load_checkpoint(path)
    model = PartDecoder(DecoderConfig(**ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    return model.eval(), ckpt
