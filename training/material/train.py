"""Train the material prediction network: the paper's stages and its ablation Settings 1-3.

* Setting 1: L_cat + L_mat (Park et al.'s classification).
* Setting 2: L_cat + L_mat + L_dis.
* Setting 3 (the paper's method): metric learning first (L_tri + L_sim on triplets sampled from D;
  SGD, lr 1e-3, momentum 0.9), then the Setting 2 loss (Adam, lr 5e-4).

A step's batch (and its augmentation) is a function of the seed and the step number, so a run
resumed from ``checkpoints/last.pt`` continues exactly where it stopped. Outputs in ``out_dir``:
``train.log`` (one line per ``log_every`` steps: step, stage, losses, steps/s), ``checkpoints/last.pt``
(every ``checkpoint_every`` steps), ``model.pt`` (final, with the held-out metrics) and ``metrics.json``.

Where this departs from the paper, and why:

* No ImageNet initialisation (nothing can be downloaded; the stem has four channels anyway).
* Metric batches are built from whole triplets of A^M (batch_size // 3 of them, one random image per
  material); B^A is then every image triplet in the batch whose materials are in A^M, as in the
  paper. Random batches over 600 materials would almost never contain a triplet.
* A^M is drawn over the materials that have training images, for the same reason.
* L_dis uses D divided by its mean off-diagonal distance (``dis_normalise``), so alpha5 = 10 does not
  swamp the cross entropies; Mat-dis is reported in raw D.
* Setting 3's metric stage trains the backbone and embedding (the heads get no gradient); its
  classification stage fine-tunes the whole network (``freeze_backbone_in_class_stage`` trains only
  the heads, the other reading of "continue to train the classification layers").
* Step budgets instead of epochs; linear warm-up and cosine decay per stage (the paper gives only
  initial learning rates).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import torch

from tmt.vision.crop import MARGIN
from training.common import (
    from_preset,
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.material.dataset import NORM_MEAN, NORM_STD, MaterialDataset
from training.material.losses import (
    LossWeights,
    batch_triplets,
    class_loss,
    metric_loss,
    normalised_distances,
    sample_material_triplets,
    triplet_codes,
)
from training.material.model import MaterialNet, MaterialNetConfig

CHECKPOINT_FORMAT = 1
SETTINGS = {
    1: "L_cat + L_mat",
    2: "L_cat + L_mat + L_dis",
    3: "metric (L_tri + L_sim), then L_cat + L_mat + L_dis",
}


@dataclass(frozen=True)
class TrainConfig:
    model: MaterialNetConfig = field(default_factory=MaterialNetConfig)
    setting: int = 3
    steps: int = 3000  # all stages together
    metric_fraction: float = 0.18  # Setting 3's metric stage: the paper's 40 of 220 epochs
    batch_size: int = 48  # a multiple of 3 (metric batches are whole triplets)
    metric_optimizer: str = "sgd"
    metric_lr: float = 1e-3
    momentum: float = 0.9
    class_optimizer: str = "adam"
    class_lr: float = 5e-4
    weight_decay: float = 0.0
    warmup_steps: int = 20  # linear warm-up at the start of each stage, then cosine decay to lr_floor * lr
    lr_floor: float = 0.05
    freeze_backbone_in_class_stage: bool = False  # Setting 3: the paper fine-tunes the whole network
    weights: LossWeights = field(default_factory=LossWeights)
    dis_normalise: str = "mean"  # see losses.normalised_distances
    triplets_per_reference: int = 8
    max_batch_triplets: int = 4096
    min_part_pixels: int = 32
    padding: float = MARGIN  # the framing of tmt.vision.crop, shared with inference
    jitter: float = 0.05
    checkpoint_every: int = 200
    eval_every: int = 0  # 0: evaluate on the test split only at the end
    log_every: int = 10
    seed: int = 0
    threads: int | None = 1
    device: str = "auto"  # auto: cuda when available, else cpu

    def __post_init__(self) -> None:
        if self.setting not in SETTINGS:
            raise ValueError(f"setting must be one of {sorted(SETTINGS)}, got {self.setting}")
        if self.batch_size < 3:
            raise ValueError("batch_size must be at least 3")

    @classmethod
    def preset(cls, name: str, **overrides) -> TrainConfig:
        """``smoke``: seconds, for tests. ``cpu``: under an hour on 2 cores. ``gpu``: the paper's network and batch."""
        presets = {
            "smoke": {
                "model": MaterialNetConfig.preset("smoke"),
                "steps": 6,
                "batch_size": 12,
                "warmup_steps": 1,
                "checkpoint_every": 3,
                "log_every": 1,
                "min_part_pixels": 16,
                "metric_fraction": 0.5,
                "metric_lr": 1e-2,
            },
            # From scratch and short: SGD at lr 1e-3 barely moves a randomly initialised net in a few
            # thousand steps, so the cpu preset's metric stage uses lr 1e-2 (the paper starts from ImageNet).
            "cpu": {
                "model": MaterialNetConfig.preset("cpu"),
                "steps": 3000,
                "batch_size": 48,
                "metric_lr": 1e-2,
            },
            "gpu": {
                "model": MaterialNetConfig.preset("gpu"),
                "steps": 40000,
                "batch_size": 180,
                "checkpoint_every": 1000,
                "eval_every": 2000,
                "log_every": 50,
                "threads": None,
                "min_part_pixels": 64,
            },
        }
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in data.items() if k in known}
        d["model"] = MaterialNetConfig.from_dict(d["model"])
        d["weights"] = LossWeights(**d["weights"])
        return cls(**d)

    def stages(self) -> list[tuple[str, int, int]]:
        """[(stage, first step, end step)]: ``metric`` and/or ``class``."""
        if self.setting != 3:
            return [("class", 0, self.steps)]
        n_metric = min(self.steps, max(1, round(self.steps * self.metric_fraction)))
        return [("metric", 0, n_metric), ("class", n_metric, self.steps)]


def stage_at(config: TrainConfig, step: int) -> tuple[str, int, int]:
    for stage in config.stages():
        if stage[1] <= step < stage[2]:
            return stage
    return config.stages()[-1]


def learning_rate(config: TrainConfig, step: int) -> float:
    name, start, end = stage_at(config, step)
    base = config.metric_lr if name == "metric" else config.class_lr
    i, n = step - start, max(end - start, 1)
    if i < config.warmup_steps:
        return base * (i + 1) / (config.warmup_steps + 1)
    t = (i - config.warmup_steps) / max(n - config.warmup_steps, 1)
    return base * (config.lr_floor + (1.0 - config.lr_floor) * 0.5 * (1.0 + math.cos(math.pi * t)))


def make_optimizer(config: TrainConfig, model: MaterialNet, stage: str) -> torch.optim.Optimizer:
    if stage == "metric":
        params, kind, lr = model.backbone_parameters(), config.metric_optimizer, config.metric_lr
    else:
        params = (
            model.head_parameters()
            if config.freeze_backbone_in_class_stage and config.setting == 3
            else list(model.parameters())
        )
        kind, lr = config.class_optimizer, config.class_lr
    if kind == "sgd":
        return torch.optim.SGD(params, lr=lr, momentum=config.momentum, weight_decay=config.weight_decay)
    if kind == "adam":
        return torch.optim.Adam(params, lr=lr, weight_decay=config.weight_decay)
    raise ValueError(f"unknown optimizer {kind!r}")


def material_vocabulary(library) -> dict:
    """Head order = library id order."""
    return {
        "ids": [s.id for s in library.specs],
        "names": [s.name for s in library.specs],
        "categories": [s.category for s in library.specs],
    }


@torch.no_grad()
def evaluate(
    model: MaterialNet,
    dataset: MaterialDataset,
    D: np.ndarray,
    *,
    seen: np.ndarray | None = None,
    batch_size: int = 64,
) -> dict | None:
    """Mat-acc, Cat-acc and Mat-dis (mean raw D between predicted and true material) on ``dataset``.

    With ``seen`` (the training split's material ids) also ``mat_acc_seen`` over the samples whose
    material the network saw in training (a small build's test split holds many unseen materials,
    which no classifier can name; Mat-dis and Cat-acc still measure them), and ``seen_share``.
    """
    if len(dataset) == 0:
        return None
    was_training = model.training
    device = next(model.parameters()).device
    model.eval()
    pred_mat, pred_cat = [], []
    for start in range(0, len(dataset), batch_size):
        x, _, _ = dataset.batch(np.arange(start, min(start + batch_size, len(dataset))))
        cat_logits, mat_logits, _ = model(x.to(device))
        pred_mat.append(mat_logits.argmax(-1).cpu().numpy())
        pred_cat.append(cat_logits.argmax(-1).cpu().numpy())
    model.train(was_training)
    pm, pc = np.concatenate(pred_mat), np.concatenate(pred_cat)
    Dn = np.asarray(D)
    metrics = {
        "samples": len(dataset),
        "mat_acc": float((pm == dataset.material).mean()),
        "cat_acc": float((pc == dataset.category).mean()),
        "mat_dis": float(Dn[pm, dataset.material].mean()),
    }
    if seen is not None:
        known = np.isin(dataset.material, seen)
        metrics["seen_share"] = float(known.mean())
        metrics["mat_acc_seen"] = float((pm == dataset.material)[known].mean()) if known.any() else None
    return metrics


def _material_categories(library) -> np.ndarray:
    from tmt.materials import CATEGORIES

    return np.array([CATEGORIES.index(s.category) for s in library.specs], dtype=np.int64)


def _metric_batch(
    config: TrainConfig, triplets: np.ndarray, by_material: dict[int, np.ndarray], rng: np.random.Generator
) -> np.ndarray:
    """batch_size // 3 triplets of A^M, each realised by one random image per material: (3 * T,) sample indices."""
    chosen = triplets[rng.integers(0, len(triplets), size=config.batch_size // 3)]  # (T, 3)
    return np.array([rng.choice(by_material[int(m)]) for m in chosen.reshape(-1)], dtype=np.int64)


def train(
    config: TrainConfig | str,
    data_dir: str | Path | list[str | Path],
    out_dir: str | Path,
    *,
    setting: int | None = None,
    steps: int | None = None,
    batch_size: int | None = None,
    seed: int | None = None,
    log: Callable[[dict], None] | None = None,
    library=None,
) -> dict:
    """Train (or resume) into ``out_dir``; returns the summary also written to ``metrics.json``.

    ``config`` is a :class:`TrainConfig` or a preset name; the keyword arguments override its fields.
    ``log(record)`` receives every log record (dicts with ``step``, ``stage``, the loss terms, ``steps_per_s``).
    """
    if isinstance(config, str):
        config = TrainConfig.preset(config)
    overrides = {
        k: v
        for k, v in {"setting": setting, "steps": steps, "batch_size": batch_size, "seed": seed}.items()
        if v is not None
    }
    config = replace(config, **overrides)
    data_dirs = [Path(d) for d in (data_dir if isinstance(data_dir, (list, tuple)) else [data_dir])]
    data_dir, out_dir = data_dirs[0], Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)

    if library is None:
        from tmt.materials import load_library

        library = load_library()
    if len(library.specs) != config.model.n_materials:
        raise ValueError(
            f"the library has {len(library.specs)} materials, the config {config.model.n_materials}"
        )
    D = library.distances()
    device = torch.device(
        ("cuda" if torch.cuda.is_available() else "cpu") if config.device == "auto" else config.device
    )
    D_loss = normalised_distances(D, config.dis_normalise).to(device)
    categories = _material_categories(library)

    ds_args = {
        "input_size": config.model.input_size,
        "min_part_pixels": config.min_part_pixels,
        "padding": config.padding,
    }
    train_ds = MaterialDataset(
        data_dirs, "train", augment=True, jitter=config.jitter, seed=config.seed, **ds_args
    )
    test_ds = MaterialDataset(data_dirs, "test", **ds_args)
    if len(train_ds) == 0:
        raise ValueError(f"no training samples in {', '.join(map(str, data_dirs))} (min_part_pixels={config.min_part_pixels})")

    triplets = sample_material_triplets(
        D,
        categories,
        materials=train_ds.materials_present,
        per_reference=config.triplets_per_reference,
        rng=np.random.default_rng([config.seed, 1]),
    )
    if config.setting == 3 and len(triplets) == 0:
        raise ValueError(
            "no material triplets: the training split needs two materials of one category and another"
        )
    codes = triplet_codes(triplets, config.model.n_materials).to(device)
    by_material = train_ds.indices_by_material()

    model = MaterialNet(config.model).to(device)
    ckpt_path = out_dir / "checkpoints" / "last.pt"
    step, elapsed, optimizer, opt_stage = 0, 0.0, None, None
    if ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if ckpt["train_config"] != config.to_dict():
            raise ValueError(
                f"{ckpt_path} was written with another config; use another out_dir to start afresh"
            )
        model.load_state_dict(ckpt["model"])
        model.to(device)
        step, elapsed, opt_stage = int(ckpt["step"]), float(ckpt["elapsed_s"]), ckpt["stage"]
        if step < config.steps:
            optimizer = make_optimizer(config, model, opt_stage)
            optimizer.load_state_dict(ckpt["optimizer"])
        emit({"event": "resume", "step": step, "stage": opt_stage})
    else:
        emit(
            {
                "event": "start",
                "device": str(device),
                "setting": config.setting,
                "steps": config.steps,
                "train_samples": len(train_ds),
                "test_samples": len(test_ds),
                "train_materials": len(by_material),
                "triplets": len(triplets),
                "params": sum(p.numel() for p in model.parameters()),
            }
        )

    def checkpoint(stage: str) -> None:
        save_checkpoint(
            ckpt_path,
            {
                "format": CHECKPOINT_FORMAT,
                "train_config": config.to_dict(),
                "model_config": config.model.to_dict(),
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict() if optimizer is not None else {},
                "stage": stage,
                "step": step,
                "elapsed_s": elapsed,
            },
        )

    model.train()
    window: dict[str, list[float]] = {}
    window_start, window_steps = time.perf_counter(), 0
    while step < config.steps:
        stage, _, _ = stage_at(config, step)
        if stage != opt_stage or optimizer is None:
            optimizer, opt_stage = make_optimizer(config, model, stage), stage
        lr = learning_rate(config, step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        t0 = time.perf_counter()
        rng = np.random.default_rng([config.seed, 2, step])
        if stage == "metric":
            indices = _metric_batch(config, triplets, by_material, rng)
            x, material, _ = (t.to(device) for t in train_ds.batch(indices, rng))
            embedding = model.forward_features(x)
            idx = batch_triplets(
                material,
                codes,
                config.model.n_materials,
                max_triplets=config.max_batch_triplets,
                generator=torch.Generator().manual_seed(int(rng.integers(2**31))),
            )
            loss, terms = metric_loss(embedding, idx, config.weights)
        else:
            indices = rng.choice(
                len(train_ds), size=config.batch_size, replace=len(train_ds) < config.batch_size
            )
            x, material, category = (t.to(device) for t in train_ds.batch(indices, rng))
            cat_logits, mat_logits, _ = model(x)
            loss, terms = class_loss(
                cat_logits,
                mat_logits,
                category,
                material,
                D_loss,
                config.weights,
                use_distance=config.setting >= 2,
            )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        elapsed += time.perf_counter() - t0
        window_steps += 1
        for k, v in {"loss": loss.item(), **terms}.items():
            window.setdefault(k, []).append(v)
        # Checkpoint before logging: whatever interrupts after a log line can resume from that step.
        if step % config.checkpoint_every == 0 or step == config.steps:
            checkpoint(stage)
        if step % config.log_every == 0 or step == config.steps:
            now = time.perf_counter()
            record = {"step": step, "stage": stage, "lr": lr}
            record.update({k: float(np.mean(v)) for k, v in window.items()})
            record["steps_per_s"] = window_steps / max(now - window_start, 1e-9)
            emit(record)
            window, window_start, window_steps = {}, now, 0
        if config.eval_every and step % config.eval_every == 0 and step < config.steps:
            emit(
                {
                    "event": "eval",
                    "step": step,
                    **(evaluate(model, test_ds, D, seen=train_ds.materials_present) or {}),
                }
            )
            window_start = time.perf_counter()

    metrics = evaluate(model, test_ds, D, seen=train_ds.materials_present)
    emit({"event": "done", "step": step, "train_s": elapsed, **(metrics or {})})
    summary = {
        "setting": config.setting,
        "setting_loss": SETTINGS[config.setting],
        "steps": step,
        "train_s": round(elapsed, 3),
        "steps_per_s": round(step / elapsed, 3) if elapsed > 0 else None,
        "train_samples": len(train_ds),
        "test_samples": len(test_ds),
        "train_materials": len(by_material),
        "material_triplets": len(triplets),
        "test_metrics": metrics,
        "data_dir": str(data_dir.resolve()),
        "data_dirs": [str(d.resolve()) for d in data_dirs],
        "seed": config.seed,
    }
    save_checkpoint(
        out_dir / "model.pt",
        {
            "format": CHECKPOINT_FORMAT,
            "train_config": config.to_dict(),
            "model_config": config.model.to_dict(),
            "model": model.state_dict(),
            "summary": summary,
            "materials": material_vocabulary(library),
            "normalisation": {"mean": list(NORM_MEAN), "std": list(NORM_STD)},
            "library_spec_sha256": getattr(library, "spec_sha", None),
        },
    )
    write_json(out_dir / "metrics.json", summary)
    return summary


def load_model(path: str | Path) -> tuple[MaterialNet, dict]:
    """Rebuild a network from a checkpoint (``model.pt`` or ``checkpoints/last.pt``); returns (model in eval mode, checkpoint)."""
    ckpt = load_checkpoint(path)
    model = MaterialNet(MaterialNetConfig.from_dict(ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model, ckpt
