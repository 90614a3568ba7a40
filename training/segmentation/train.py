"""Train the PhotoShape+ segmentation network on one category's renders (cross-entropy, AdamW).

A run directory holds ``train.log``, ``checkpoints/last.pt`` (resumed from), ``model.pt`` and
``metrics.json`` (held-out pixel accuracy and mean IoU on the build's test split: shapes never trained on).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from tmt.data.build import build_category
from tmt.labels import vocabulary
from training.common import (
    from_preset,
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.loop import LoopPlan, run_scheduled
from training.segmentation.dataset import SegmentationSet, segmentation_metrics
from training.segmentation.model import SegNet, SegNetConfig


@dataclass(frozen=True)
class TrainConfig:
    model: SegNetConfig = field(default_factory=SegNetConfig)
    steps: int = 1500
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    checkpoint_every: int = 250
    log_every: int = 50
    threads: int | None = 1
    seed: int = 0
    train_limit: int | None = None

    @classmethod
    def preset(cls, name: str, **overrides) -> TrainConfig:
        presets = {
            "smoke": {
                "model": SegNetConfig.preset("smoke"),
                "steps": 4,
                "batch_size": 2,
                "checkpoint_every": 2,
                "log_every": 1,
            },
            "cpu": {"model": SegNetConfig.preset("cpu")},
            "gpu": {"model": SegNetConfig.preset("gpu"), "steps": 20000, "batch_size": 32, "threads": None},
        }
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate(model: SegNet, data: SegmentationSet, n_classes: int, batch: int = 32) -> dict:
    model.eval()
    predicted = []
    with torch.no_grad():
        for start in range(0, len(data), batch):
            x, _ = data.batch(np.arange(start, min(start + batch, len(data))))
            predicted.append(model(torch.from_numpy(x)).argmax(1).numpy())
    metrics = segmentation_metrics(np.concatenate(predicted), data.labels, n_classes)
    metrics["views"] = len(data)
    return metrics


def train(
    config: TrainConfig, data_dir: str | Path, out_dir: str | Path, log=None, stop_at: int | None = None
) -> dict | None:
    """Train (or resume) into ``out_dir``. ``stop_at``: checkpoint and return None at that step, as an
    interrupted run would (the tests resume from there)."""
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    category = build_category(data_dir)
    n_classes = len(vocabulary(category)) + 1
    model_config = SegNetConfig(**{**config.model.to_dict(), "n_classes": n_classes})
    emit = start_run(out_dir, config.threads, config.seed, log)
    started = time.perf_counter()
    train_set = SegmentationSet(data_dir, "train", model_config.input_size, config.train_limit)
    test_set = SegmentationSet(data_dir, "test", model_config.input_size)
    model = SegNet(model_config)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.lr, total_steps=config.steps)
    last = out_dir / "checkpoints" / "last.pt"
    def batch_loss(step: int) -> torch.Tensor:
        rng = np.random.default_rng([config.seed, step])  # a step's batch depends only on seed and step
        x, y = train_set.batch(rng.integers(0, len(train_set), config.batch_size), rng)
        return F.cross_entropy(model(torch.from_numpy(x)), torch.from_numpy(y))

    plan = LoopPlan(config.steps, config.log_every, config.checkpoint_every, stop_at=stop_at)
    step = run_scheduled(model, optimiser, schedule, last, plan, batch_loss, emit=emit)
    if step is None:
        return None
    metrics = evaluate(model, test_set, n_classes)
    payload = {
        "model": model.state_dict(),
        "model_config": model_config.to_dict(),
        "category": category,
        "config": config.to_dict(),
        "data": str(data_dir),
    }
    save_checkpoint(out_dir / "model.pt", payload)
    summary = {
        "category": category,
        "steps": step,
        "test_metrics": metrics,
        "train_views": len(train_set),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    write_json(out_dir / "metrics.json", summary)
    emit({"done": True, **{f"test_{k}": v for k, v in metrics.items()}})
    return summary


def load_model(path: str | Path) -> tuple[SegNet, dict]:
    ckpt = load_checkpoint(path)
    model = SegNet(SegNetConfig.from_dict(ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    return model.eval(), ckpt
