"""Train the image translation network on a ``tmt data pairs`` directory (one network per category).

A step's batch, its mirroring and its pseudo-exemplar distortion are functions of the seed and the
step number, so a run resumed from ``checkpoints/last.pt`` continues exactly where it stopped.
Outputs in ``out_dir``: ``train.log`` (one line per ``log_every`` steps: step, loss terms, steps/s),
``checkpoints/last.pt`` (every ``checkpoint_every`` steps), ``model.pt`` (final, with the held-out
metrics) and ``metrics.json``.

Held-out metrics (test pairs, whose shapes come from a seed range the training pairs never use):

* ``seg_pixel_acc``: argmax of P̂_s equals P_s, over the exemplar's object pixels (pooled);
* ``seg_miou``: per pair, the mean IoU (within the exemplar's object pixels) over the labels present in
  P_s, averaged over pairs;
* ``color_lab_l2``: mean CIELAB distance (ΔE76) between Ô_c and O_c over O's object pixels.

Baselines on the same pairs, so the numbers mean something: ``mean_color_majority`` (Ô_c = P_c's mean
object colour everywhere, P̂_s = O_s's majority object label everywhere) and ``identity`` (no warping:
Ô_c = P_c, P̂_s = O_s pixel for pixel; both crops are object-centred, so this is a strong baseline).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import torch

from training.common import (
    from_preset,
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.loop import LoopPlan, LoopState, run_loop, update
from training.translation.dataset import PairsDataset, to_uint8
from training.translation.losses import FeatureNet, LossWeights, translation_losses
from training.translation.model import TranslationNet, TranslationNetConfig

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class TrainConfig:
    model: TranslationNetConfig = field(default_factory=TranslationNetConfig)
    steps: int = 1000
    batch_size: int = 4
    aux_batch: int = 0  # samples per batch for the domain and pseudo-exemplar terms (0: all; see losses)
    lr: float = 2e-4
    betas: tuple[float, float] = (0.5, 0.999)  # CoCosNet's Adam betas
    weights: LossWeights = field(default_factory=LossWeights)
    checkpoint_every: int = 100
    eval_every: int = 0  # 0: evaluate only at the end
    log_every: int = 10
    seed: int = 0
    threads: int | None = 1
    device: str = "auto"

    @classmethod
    def preset(cls, name: str, **overrides) -> TrainConfig:
        """``smoke``: seconds, for tests. ``cpu``: about 15 min on 2 cores at 128 px. ``gpu``: 256 px, 64x64 features."""
        presets = {
            "smoke": {
                "model": TranslationNetConfig.preset("smoke"),
                "steps": 4,
                "batch_size": 2,
                "lr": 1e-3,
                "checkpoint_every": 2,
                "log_every": 1,
            },
            "cpu": {
                "model": TranslationNetConfig.preset("cpu"),
                "steps": 900,
                "batch_size": 4,
                "aux_batch": 2,
                "lr": 5e-4,
            },
            "gpu": {
                "model": TranslationNetConfig.preset("gpu"),
                "steps": 40000,
                "batch_size": 16,
                "lr": 2e-4,
                "checkpoint_every": 1000,
                "eval_every": 2000,
                "log_every": 50,
                "threads": None,
            },
        }
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        d["weights"] = self.weights.to_dict()
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in data.items() if k in known}
        d["model"] = TranslationNetConfig.from_dict(d["model"])
        d["weights"] = LossWeights.from_dict(d["weights"])
        d["betas"] = tuple(d["betas"])
        return cls(**d)


# --------------------------------------------------------------------------- metrics


def _seg_scores(pred: np.ndarray, truth: np.ndarray) -> tuple[int, int, list[float]]:
    """pred, truth (N, H, W) label ids -> (correct object pixels, object pixels, per-pair mIoU)."""
    obj = truth > 0
    correct, total, mious = int((pred == truth)[obj].sum()), int(obj.sum()), []
    for p, t, m in zip(pred, truth, obj):
        p, t = p[m], t[m]
        ious = [((p == lab) & (t == lab)).sum() / ((p == lab) | (t == lab)).sum() for lab in np.unique(t)]
        if ious:
            mious.append(float(np.mean(ious)))
    return correct, total, mious


def _lab_error(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> tuple[float, int]:
    """pred, truth (N, H, W, 3) uint8, mask (N, H, W) bool -> (sum of ΔE76 over mask, pixel count)."""
    from tmt.materials.perceptual import srgb_to_lab

    d = np.linalg.norm(srgb_to_lab(pred[mask]) - srgb_to_lab(truth[mask]), axis=-1)
    return float(d.sum()), int(mask.sum())


class _Scores:
    def __init__(self) -> None:
        self.correct = self.pixels = self.lab_px = 0
        self.lab_sum = 0.0
        self.mious: list[float] = []

    def add(self, seg_pred, seg_true, color_pred, color_true, o_mask) -> None:
        c, t, m = _seg_scores(seg_pred, seg_true)
        s, n = _lab_error(color_pred, color_true, o_mask)
        self.correct, self.pixels, self.lab_px, self.lab_sum = (
            self.correct + c,
            self.pixels + t,
            self.lab_px + n,
            self.lab_sum + s,
        )
        self.mious += m

    def result(self) -> dict:
        return {
            "seg_pixel_acc": self.correct / max(self.pixels, 1),
            "seg_miou": float(np.mean(self.mious)) if self.mious else None,
            "color_lab_l2": self.lab_sum / max(self.lab_px, 1),
        }


@torch.no_grad()
def evaluate(net: TranslationNet, dataset: PairsDataset, *, batch_size: int = 16) -> dict | None:
    """Held-out metrics of ``net`` and of the two baselines on ``dataset`` (see the module docstring)."""
    if len(dataset) == 0:
        return None
    was_training = net.training
    device = next(net.parameters()).device
    n_classes = net.config.n_classes
    net.eval()
    model, trivial, identity = _Scores(), _Scores(), _Scores()
    for start in range(0, len(dataset), batch_size):
        idx = np.arange(start, min(start + batch_size, len(dataset)))
        batch = dataset.batch(idx, n_classes)
        color, seg, _ = net(batch["o_onehot"].to(device), batch["p_c"].to(device))
        p_s, o_s = dataset.p_s[idx], dataset.o_s[idx]
        p_c, o_c = dataset.p_c[idx], dataset.o_c[idx]
        o_mask = o_s > 0
        model.add(seg.argmax(1).cpu().numpy(), p_s, to_uint8(color), o_c, o_mask)
        # Baselines.
        majority = np.array(
            [np.bincount(o[o > 0], minlength=n_classes).argmax() if (o > 0).any() else 0 for o in o_s]
        )
        p_mask = (p_s > 0)[..., None]
        mean_rgb = (p_c * p_mask).sum((1, 2)) / np.maximum(p_mask.sum((1, 2)), 1)  # (N, 3)
        flat = np.broadcast_to(np.round(mean_rgb)[:, None, None, :], o_c.shape).astype(np.uint8)
        trivial.add(np.broadcast_to(majority[:, None, None], p_s.shape), p_s, flat, o_c, o_mask)
        identity.add(o_s, p_s, p_c, o_c, o_mask)
    net.train(was_training)
    return {
        "pairs": len(dataset),
        **model.result(),
        "baselines": {"mean_color_majority": trivial.result(), "identity": identity.result()},
    }


# --------------------------------------------------------------------------- the loop


def load_model(path: str | Path) -> tuple[TranslationNet, dict]:
    """Rebuild a network from ``model.pt`` or ``checkpoints/last.pt``; returns (model in eval mode, checkpoint)."""
    ckpt = load_checkpoint(path)
    net = TranslationNet(TranslationNetConfig.from_dict(ckpt["model_config"]))
    net.load_state_dict(ckpt["model"])
    net.eval()
    return net, ckpt


def train(
    config: TrainConfig | str,
    data_dir: str | Path,
    out_dir: str | Path,
    *,
    steps: int | None = None,
    seed: int | None = None,
    log: Callable[[dict], None] | None = None,
) -> dict:
    """Train (or resume) into ``out_dir``; returns the summary also written to ``metrics.json``.

    ``config`` is a :class:`TrainConfig` or a preset name; ``n_classes`` is set from the data's category.
    ``log(record)`` receives every log record (``step``, the loss terms, ``steps_per_s``).
    """
    from tmt.labels import vocabulary

    if isinstance(config, str):
        config = TrainConfig.preset(config)
    overrides = {
        k: v for k, v in {"steps": steps, "seed": seed}.items() if v is not None
    }
    config = replace(config, **overrides)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)

    size = config.model.input_size
    train_ds = PairsDataset(data_dir, "train", size=size)
    test_ds = PairsDataset(data_dir, "test", size=size)
    if len(train_ds) == 0:
        raise ValueError(f"no training pairs in {data_dir}")
    vocab = vocabulary(train_ds.category)
    config = replace(config, model=replace(config.model, n_classes=len(vocab) + 1))
    device = torch.device(
        ("cuda" if torch.cuda.is_available() else "cpu") if config.device == "auto" else config.device
    )
    net = TranslationNet(config.model).to(device)
    feats = FeatureNet.random(seed=config.seed).to(device)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr, betas=config.betas)

    ckpt_path = out_dir / "checkpoints" / "last.pt"
    state = LoopState()
    if ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        # Everything but the step budget must match: a run may be resumed with more steps.
        if {**ckpt["train_config"], "steps": None} != {**config.to_dict(), "steps": None}:
            raise ValueError(
                f"{ckpt_path} was written with another config; use another out_dir to start afresh"
            )
        net.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        state = LoopState(int(ckpt["step"]), float(ckpt["elapsed_s"]))
        emit({"event": "resume", "step": state.step})
    else:
        emit(
            {
                "event": "start",
                "device": str(device),
                "category": train_ds.category,
                "steps": config.steps,
                "train_pairs": len(train_ds),
                "test_pairs": len(test_ds),
                "params": sum(p.numel() for p in net.parameters()),
                "feature_net": feats.source,
            }
        )

    def checkpoint(path: Path, extra: dict | None = None) -> None:
        save_checkpoint(
            path,
            {
                "format": CHECKPOINT_FORMAT,
                "train_config": config.to_dict(),
                "model_config": config.model.to_dict(),
                "model": net.state_dict(),
                "optimizer": optimizer.state_dict(),
                "step": state.step,
                "elapsed_s": state.elapsed,
                **(extra or {}),
            },
        )

    def take_step(step: int) -> dict[str, float]:
        rng = np.random.default_rng([config.seed, 2, step])
        idx = rng.integers(0, len(train_ds), size=config.batch_size)
        batch = {k: v.to(device) for k, v in train_ds.batch(idx, config.model.n_classes, rng).items()}
        gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
        net.train()
        total, terms, _ = translation_losses(net, feats, batch, config.weights, gen, config.aux_batch)
        update(optimizer, total)
        return {"loss": float(total.detach()), **terms}

    def evaluate_now() -> dict:
        metrics = evaluate(net, test_ds) or {}
        return {k: v for k, v in metrics.items() if k != "baselines"}

    plan = LoopPlan(config.steps, config.log_every, config.checkpoint_every, config.eval_every)
    run_loop(state, plan, take_step, emit=emit, save=lambda: checkpoint(ckpt_path), evaluate=evaluate_now)
    step, elapsed = state.step, state.elapsed

    metrics = evaluate(net, test_ds)
    manifest = json.loads((data_dir / "manifest.json").read_text())
    summary = {
        "category": train_ds.category,
        "data_dir": str(data_dir),
        "data_manifest": manifest,
        "train_pairs": len(train_ds),
        "test_pairs": len(test_ds),
        "steps": step,
        "seed": config.seed,
        "train_seconds": round(elapsed, 2),
        "steps_per_s": round(step / elapsed, 4) if elapsed else None,
        "feature_net": feats.source,
        "label_ids": list(range(len(vocab) + 1)),
        "label_paths": ["background", *vocab.paths],
        "metrics": metrics,
    }
    checkpoint(out_dir / "model.pt", {"summary": summary})
    write_json(out_dir / "metrics.json", summary)
    if metrics:
        emit({"event": "done", "step": step, **{k: v for k, v in metrics.items() if k != "baselines"}})
    return summary
