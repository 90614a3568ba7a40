"""Train the camera pose network.

Loss: azimuth-bin cross entropy (soft circular Gaussian targets, so a neighbouring bin costs less
than the mirror) + L1 on the unit (sin, cos) of the azimuth + L1 on elevation and fov, each in units
of its scale in :class:`~training.pose.model.PoseNetConfig`. Adam, linear warm-up then cosine decay.

A step's batch (and its augmentation) is a function of the seed and the step number, so a run
resumed from ``checkpoints/last.pt`` continues where it stopped. Outputs in ``out_dir``: ``train.log``
(step, lr, losses, steps/s; held-out metrics every ``eval_every`` steps), ``checkpoints/last.pt``
(every ``checkpoint_every`` steps), ``model.pt`` (final, with the held-out metrics) and ``metrics.json``.

Held-out metrics are on the ``test`` split's views (unaugmented, the inference framing): median
wrapped azimuth error, accuracy within 15 and 30 degrees, the mirror-mistake share, median elevation
and fov errors; see :func:`training.pose.model.pose_metrics`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from training.common import (
    from_preset,
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.loop import LoopPlan, LoopState, run_loop, update
from training.pose.dataset import PoseDataset, build_dirs
from training.pose.model import DECODE_MODES, PoseNet, PoseNetConfig, count_parameters, decode, pose_metrics

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class LossWeights:
    bins: float = 1.0
    sincos: float = 1.0
    elevation: float = 1.0
    fov: float = 0.5  # weakly observable in a normalised crop: a secondary output


@dataclass(frozen=True)
class TrainConfig:
    model: PoseNetConfig = field(default_factory=PoseNetConfig)
    steps: int = 3000
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 0.0
    warmup_steps: int = 100
    lr_floor: float = 0.02  # cosine decay to lr_floor * lr
    weights: LossWeights = field(default_factory=LossWeights)
    bin_sigma_deg: float = 7.5  # width of the soft bin targets
    flip: float = 0.5  # probability of a horizontal flip (with the azimuth negated)
    box_jitter: float = 0.04  # crop window jitter, share of its side (scale, and shift in x and y)
    colour_jitter: float = 0.2
    checkpoint_every: int = 250
    eval_every: int = 0  # 0: evaluate on the test split only at the end
    log_every: int = 25
    seed: int = 0
    threads: int | None = 1
    prefetch: int = 0  # threads preparing batches ahead (0: the loop makes each batch itself)
    device: str = "auto"  # auto: cuda when available, else cpu

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 2:
            raise ValueError("steps must be at least 1 and batch_size at least 2 (batch norm)")

    @classmethod
    def preset(cls, name: str, **overrides) -> TrainConfig:
        """``smoke``: seconds, for tests. ``cpu``: about 15-20 min on 2 cores. ``gpu``: 224 px, longer, bigger batches."""
        presets: dict[str, dict] = {
            "smoke": {
                "model": PoseNetConfig.preset("smoke"),
                "steps": 8,
                "batch_size": 8,
                "warmup_steps": 2,
                "checkpoint_every": 4,
                "log_every": 2,
            },
            "cpu": {"model": PoseNetConfig.preset("cpu"), "eval_every": 500},
            "gpu": {
                "model": PoseNetConfig.preset("gpu"),
                "steps": 30000,
                "batch_size": 128,
                "lr": 1e-3,
                "weight_decay": 1e-5,
                "warmup_steps": 500,
                "checkpoint_every": 1000,
                "eval_every": 2000,
                "log_every": 100,
                "threads": None,
                "prefetch": 6,
            },
        }
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in names}
        values["model"] = PoseNetConfig.from_dict(values.get("model", {}))
        values["weights"] = LossWeights(**values.get("weights", {}))
        return cls(**values)


# --------------------------------------------------------------------------- losses


def soft_bin_targets(azimuth_deg: torch.Tensor, bins: int, sigma_deg: float) -> torch.Tensor:
    """(B,) degrees -> (B, bins) circular Gaussian over the bin centres, rows summing to 1."""
    width = 360.0 / bins
    centres = -180.0 + width * (torch.arange(bins, dtype=torch.float32, device=azimuth_deg.device) + 0.5)
    diff = torch.remainder(azimuth_deg[:, None] - centres[None, :] + 180.0, 360.0) - 180.0  # (B, bins)
    if sigma_deg <= 0:  # hard targets
        return F.one_hot(diff.abs().argmin(dim=1), bins).float()
    weights = torch.exp(-0.5 * (diff / sigma_deg) ** 2)
    return weights / weights.sum(dim=1, keepdim=True)


def pose_loss(
    outputs: Sequence[torch.Tensor],
    targets: dict[str, torch.Tensor],
    model_config: PoseNetConfig,
    weights: LossWeights,
    bin_sigma_deg: float,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted sum of the four terms; returns it and the terms as floats."""
    logits, sincos, elevation, fov = outputs
    az = targets["azimuth_deg"]
    soft = soft_bin_targets(az, model_config.azimuth_bins, bin_sigma_deg)
    l_bins = -(soft * F.log_softmax(logits, dim=1)).sum(dim=1).mean()
    rad = torch.deg2rad(az)
    target_sc = torch.stack([torch.sin(rad), torch.cos(rad)], dim=1)  # (B, 2)
    l_sincos = (sincos - target_sc).abs().sum(dim=1).mean()
    l_elev = ((elevation - targets["elevation_deg"]) / model_config.elevation_scale).abs().mean()
    l_fov = ((fov - targets["fov_deg"]) / model_config.fov_scale).abs().mean()
    total = (
        weights.bins * l_bins + weights.sincos * l_sincos + weights.elevation * l_elev + weights.fov * l_fov
    )
    terms = {
        "loss": float(total.detach()),
        "l_bins": float(l_bins.detach()),
        "l_sincos": float(l_sincos.detach()),
        "l_elev": float(l_elev.detach()),
        "l_fov": float(l_fov.detach()),
    }
    return total, terms


def learning_rate(config: TrainConfig, step: int) -> float:
    if step < config.warmup_steps:
        return config.lr * (step + 1) / config.warmup_steps
    span = max(config.steps - config.warmup_steps, 1)
    t = min((step - config.warmup_steps) / span, 1.0)
    return config.lr * (config.lr_floor + (1.0 - config.lr_floor) * 0.5 * (1.0 + math.cos(math.pi * t)))


def batch_indices(n: int, batch_size: int, seed: int, step: int) -> tuple[np.ndarray, np.random.Generator]:
    """The step's view indices and the generator for its augmentation (a function of seed and step)."""
    rng = np.random.default_rng([seed, step])
    return rng.choice(n, size=batch_size, replace=n < batch_size), rng


# --------------------------------------------------------------------------- evaluation


@torch.no_grad()
def predict(model: PoseNet, dataset: PoseDataset, device: torch.device, batch_size: int = 64) -> list:
    """Raw outputs (numpy, in OUTPUT_NAMES order) for every view of ``dataset``, unaugmented."""
    was_training = model.training
    model.eval()
    chunks: list[list[np.ndarray]] = []
    for start in range(0, len(dataset), batch_size):
        x, _ = dataset.batch(np.arange(start, min(start + batch_size, len(dataset))))
        chunks.append([o.cpu().numpy() for o in model(x.to(device))])
    model.train(was_training)
    return [np.concatenate(parts) for parts in zip(*chunks)] if chunks else []


def evaluate(model: PoseNet, dataset: PoseDataset, device: torch.device) -> dict:
    """Held-out metrics (hybrid decoding) plus the median azimuth error of each decoding mode."""
    if len(dataset) == 0:
        return {"views": 0}
    outputs = predict(model, dataset, device)
    decoded = {mode: decode(outputs, model.config, mode=mode) for mode in DECODE_MODES}
    d = decoded["hybrid"]
    metrics = pose_metrics(
        d["azimuth_deg"], dataset.azimuth, d["elevation_deg"], dataset.elevation, d["fov_deg"], dataset.fov
    )
    for mode in DECODE_MODES:
        m = pose_metrics(decoded[mode]["azimuth_deg"], dataset.azimuth)
        metrics[f"azimuth_median_deg_{mode}"] = m["azimuth_median_deg"]
        metrics[f"mirror_share_{mode}"] = m["mirror_share"]
    categories = sorted({v.category for v in dataset.views})
    if len(categories) > 1:
        cats = np.array([v.category for v in dataset.views])
        metrics["by_category"] = {
            c: pose_metrics(
                d["azimuth_deg"][cats == c],
                dataset.azimuth[cats == c],
                d["elevation_deg"][cats == c],
                dataset.elevation[cats == c],
            )
            for c in categories
        }
    return metrics


# --------------------------------------------------------------------------- the loop


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def train(
    config: TrainConfig | str,
    data_dirs,
    out_dir: str | Path,
    *,
    steps: int | None = None,
    batch_size: int | None = None,
    seed: int | None = None,
    log: Callable[[dict], None] | None = None,
) -> dict:
    """Train (or resume) into ``out_dir``; returns the summary also written to ``metrics.json``.

    ``config`` is a :class:`TrainConfig` or a preset name; the keyword arguments override its fields.
    ``data_dirs``: one or several ``tmt data build`` directories (or directories holding them).
    ``log(record)`` receives every log record.
    """
    if isinstance(config, str):
        config = TrainConfig.preset(config)
    overrides = {
        k: v for k, v in {"steps": steps, "batch_size": batch_size, "seed": seed}.items() if v is not None
    }
    config = replace(config, **overrides)
    wall_start = time.perf_counter()
    dirs = build_dirs(data_dirs)
    out_dir = Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)
    device = _device(config.device)

    ckpt_path = out_dir / "checkpoints" / "last.pt"
    ckpt = load_checkpoint(ckpt_path) if ckpt_path.exists() else None
    # Only the step budget may change on resume (to extend a run; the cosine schedule stretches).
    if ckpt is not None and {**ckpt["train_config"], "steps": config.steps} != config.to_dict():
        raise ValueError(f"{ckpt_path} was written with another config; use another out_dir to start afresh")

    size = config.model.input_size
    train_ds = PoseDataset(
        dirs,
        "train",
        input_size=size,
        augment=True,
        flip=config.flip,
        box_jitter=config.box_jitter,
        colour_jitter=config.colour_jitter,
    )
    test_ds = PoseDataset(dirs, "test", input_size=size)
    if len(train_ds) < 2:
        raise ValueError(f"fewer than two training views in {[str(d) for d in dirs]}")

    model = PoseNet(config.model).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    state = LoopState()
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        state = LoopState(int(ckpt["step"]), float(ckpt["elapsed_s"]))
        emit(
            {
                "event": "resume",
                "step": state.step,
                "steps": config.steps,
                "was_steps": ckpt["train_config"]["steps"],
            }
        )
    else:
        emit(
            {
                "event": "start",
                "device": str(device),
                "steps": config.steps,
                "batch_size": config.batch_size,
                "train_views": len(train_ds),
                "test_views": len(test_ds),
                "params": count_parameters(model),
                "threads": torch.get_num_threads(),
            }
        )

    data = [str(d) for d in dirs]

    def payload() -> dict:
        return {
            "format": CHECKPOINT_FORMAT,
            "train_config": config.to_dict(),
            "model_config": config.model.to_dict(),
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "step": state.step,
            "elapsed_s": state.elapsed,
            "data": data,
            "seed": config.seed,
        }

    def make_batch(at: int):
        indices, rng = batch_indices(len(train_ds), config.batch_size, config.seed, at)
        return train_ds.batch(indices, rng)

    # Batches are a function of the step, so threads can prepare the next ones (cv2 and torch release the
    # GIL) without changing what a step sees; on the CPU presets the loop makes them itself.
    pool = ThreadPoolExecutor(config.prefetch) if config.prefetch > 0 else None
    ahead: dict[int, Future] = {}

    def next_batch(at: int):
        if pool is None:
            return make_batch(at)
        for s in range(at, min(at + 2 * config.prefetch, config.steps)):
            if s not in ahead:
                ahead[s] = pool.submit(make_batch, s)
        return ahead.pop(at).result()

    def take_step(step: int) -> dict[str, float]:
        lr = learning_rate(config, step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        x, targets = next_batch(step)
        x, targets = x.to(device), {k: v.to(device) for k, v in targets.items()}
        model.train()
        loss, terms = pose_loss(model(x), targets, config.model, config.weights, config.bin_sigma_deg)
        update(optimizer, loss)
        return {**terms, "lr": lr}

    def evaluate_now() -> dict:
        return {k: v for k, v in evaluate(model, test_ds, device).items() if not isinstance(v, dict)}

    plan = LoopPlan(config.steps, config.log_every, config.checkpoint_every, config.eval_every)
    run_loop(state, plan, take_step, emit=emit, save=lambda: save_checkpoint(ckpt_path, payload()), evaluate=evaluate_now)
    step, elapsed = state.step, state.elapsed

    if pool is not None:
        pool.shutdown(cancel_futures=True)
    metrics = evaluate(model, test_ds, device)
    subset = PoseDataset(dirs, "train", input_size=size, max_views=256)
    train_metrics = evaluate(model, subset, device)
    emit({"event": "eval", "step": step, **{k: v for k, v in metrics.items() if not isinstance(v, dict)}})
    summary = {
        "steps": step,
        "train_seconds": round(elapsed, 3),  # optimisation steps only, all sessions of a resumed run
        "wall_seconds": round(
            time.perf_counter() - wall_start, 3
        ),  # this session, data loading and evaluation too
        "steps_per_s": round(step / elapsed, 3) if elapsed else None,
        "train_views": len(train_ds),
        "test_views": len(test_ds),
        "params": count_parameters(model),
        "device": str(device),
        "data": data,
        "seed": config.seed,
        "metrics": metrics,
        "train_subset_metrics": train_metrics,
        "config": config.to_dict(),
    }
    final = payload()
    final.pop("optimizer")
    final["metrics"] = metrics
    final["summary"] = {k: v for k, v in summary.items() if k != "config"}
    save_checkpoint(out_dir / "model.pt", final)
    write_json(out_dir / "metrics.json", summary)
    return summary


def load_model(path: str | Path) -> tuple[PoseNet, dict]:
    """Rebuild the network from a checkpoint (``model.pt`` or ``checkpoints/last.pt``); eval mode, on the CPU."""
    ckpt = load_checkpoint(path)
    model = PoseNet(PoseNetConfig.from_dict(ckpt["model_config"]))
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model, ckpt
