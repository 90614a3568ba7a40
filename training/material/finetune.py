"""Fine-tuning the backbone's top stage together with the material head (issue 13: "pretrained, fine-tuned").

EfficientNet-Lite0's stride-32 stage (blocks 11-15, a 7 x 7 grid at 224 px) is trained with the Setting 3
head on the renders' regions, starting from ImageNet and from the head trained on frozen descriptors.
Everything below it stays frozen, so its input, the stride-16 map, is computed once with the descriptors
(``features.FeatureConfig.keep_maps``) and a step costs only the top stage: on two CPU cores the whole
network could not be fine-tuned in a session. BatchNorm keeps its ImageNet statistics, which batches of
a few dozen images would only corrupt.

The run directory is ``tmt train material``'s (its ``features_*.npz`` with maps and ``setting3/model.pt``);
the tuned stage and head go to ``out_dir/model.pt``, with checkpoints a restarted run resumes from.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from tmt.vision.regions import LITE0, POOLED_CHANNELS
from training.common import load_checkpoint, save_checkpoint, start_run, write_json
from training.loop import LoopPlan, LoopState, run_loop, update
from training.material.backbone import TAPS, pretrained_efficientnet
from training.material.head import FeatureSet, MaterialHead, cosine_lr, load_head
from training.material.losses import LossWeights, class_loss, normalised_distances

S32 = slice(POOLED_CHANNELS - 320, POOLED_CHANNELS)  # the stride-32 map's pooled channels in a descriptor


@dataclass(frozen=True)
class FinetuneConfig:
    steps: int = 3000
    images: int = 24  # images per batch, with all their regions
    stage_lr: float = 1e-4
    head_lr: float = 3e-4
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    log_every: int = 100
    checkpoint_every: int = 500


class TopStage(nn.Module):
    """The backbone's blocks after the stride-16 tap: (B, 112, 14, 14) -> (B, 320, 7, 7)."""

    def __init__(self, net: nn.Module | None = None) -> None:
        super().__init__()
        net = net or pretrained_efficientnet()
        self.blocks = nn.ModuleList(net._blocks[TAPS[2] + 1 : TAPS[3] + 1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for block in self.blocks:
            x = block(x)
        return x

    def train(self, mode: bool = True) -> TopStage:
        super().train(mode)
        for module in self.modules():
            if isinstance(module, nn.BatchNorm2d):
                module.eval()
        return self


@dataclass
class MapSet:
    """A split's descriptors with the maps the top stage reads (``features.build_features`` with keep_maps)."""

    regions: FeatureSet
    image: np.ndarray  # (N,) the image each region comes from
    weights: np.ndarray  # (N, 49) float32 pooling weights on the stride-32 grid
    maps: np.ndarray  # (I, 112, 14, 14) float16 stride-16 maps

    @classmethod
    def load(cls, path: str | Path) -> MapSet:
        regions = FeatureSet.load(path)
        if regions.layout != LITE0:  # the top stage is Lite0's blocks, and S32 its columns
            raise ValueError(f"{path}: fine-tuning takes descriptors read with the shared Lite0 backbone, not "
                             f"{regions.backbone}")
        with np.load(path) as d:
            return cls(regions, d["image"], d["weights"].astype(np.float32), d["maps"])

    def subset(self, keep: np.ndarray) -> MapSet:
        return MapSet(self.regions.subset(keep), self.image[keep], self.weights[keep], self.maps)

    def split_by_shape(self, every: int = 10) -> tuple[MapSet, MapSet]:
        """(train, validation) as ``FeatureSet.split_by_shape``: every ``every``-th shape held out."""
        val = self.regions.held_out(every)
        return (self, self) if val is None else (self.subset(~val), self.subset(val))

    def by_image(self) -> dict[int, np.ndarray]:
        order = np.argsort(self.image, kind="stable")
        images, starts = np.unique(self.image[order], return_index=True)
        return {int(i): rows for i, rows in zip(images, np.split(order, starts[1:]))}


def tuned_rows(stage: TopStage, data: MapSet, images: np.ndarray, rows_of: dict[int, np.ndarray]):
    """(descriptor rows, (R, D) descriptors with the tuned stage's pooled stride-32 features) for ``images``."""
    rows = np.concatenate([rows_of[int(i)] for i in images])
    local = np.concatenate([np.full(len(rows_of[int(i)]), k) for k, i in enumerate(images)])
    s32 = stage(torch.from_numpy(data.maps[images].astype(np.float32))).flatten(2)  # (B, 320, 49)
    pooled = torch.einsum("rk,rck->rc", torch.from_numpy(data.weights[rows]), s32[torch.from_numpy(local)])
    x = torch.from_numpy(data.regions.x[rows]).clone()
    x[:, S32] = pooled
    return rows, x


@torch.no_grad()
def tuned_features(stage: TopStage, data: MapSet, chunk: int = 64) -> FeatureSet:
    """The split's descriptors with the tuned stage in place of the frozen one."""
    stage.eval()
    rows_of = data.by_image()
    images = np.array(sorted(rows_of))
    x = data.regions.x.copy()
    for i in range(0, len(images), chunk):
        rows, tuned = tuned_rows(stage, data, images[i : i + chunk], rows_of)
        x[rows] = tuned.numpy()
    return replace(data.regions, x=x)


def finetune(run_dir: str | Path, out_dir: str | Path, config: FinetuneConfig, D: np.ndarray, *, log=None):
    """Train the top stage and the head on the run's training split (its validation shapes left out)."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)
    data = MapSet.load(run_dir / "features_train.npz")
    train, _ = data.split_by_shape()  # the validation shapes the head was not trained on either
    head, _ = load_head(run_dir / "setting3" / "model.pt")
    stage = TopStage()
    checkpoint = out_dir / "checkpoint.pt"
    state = LoopState()
    params = [{"params": stage.parameters(), "lr": config.stage_lr}, {"params": head.parameters(), "lr": config.head_lr}]
    optimizer = torch.optim.Adam(params, weight_decay=config.weight_decay)
    if checkpoint.exists():
        saved = load_checkpoint(checkpoint)
        stage.load_state_dict(saved["stage"])
        head.load_state_dict(saved["head"])
        optimizer.load_state_dict(saved["optimizer"])
        state = LoopState(int(saved["step"]), float(saved.get("elapsed_s", 0.0)))
    rng = np.random.default_rng([config.seed, state.step])
    rows_of = train.by_image()
    images = np.array(sorted(rows_of))
    labels_material = torch.from_numpy(train.regions.material)
    labels_category = torch.from_numpy(train.regions.category)
    Dn, weights = normalised_distances(D), LossWeights()

    def take_step(step: int) -> dict[str, float]:
        stage.train()
        head.train()
        head.noise = 0.1
        for group, base in zip(optimizer.param_groups, (config.stage_lr, config.head_lr)):
            group["lr"] = cosine_lr(step, 0, config.steps, base)
        batch = rng.choice(images, size=config.images, replace=False)
        rows, x = tuned_rows(stage, train, batch, rows_of)
        cat, mat, _ = head(x)
        idx = torch.from_numpy(rows)
        loss, terms = class_loss(cat, mat, labels_category[idx], labels_material[idx], Dn, weights)
        update(optimizer, loss)
        return {"loss": loss.item(), **terms, "regions": len(rows)}

    def save() -> None:
        save_checkpoint(checkpoint, {
            "stage": stage.state_dict(), "head": head.state_dict(), "optimizer": optimizer.state_dict(),
            "step": state.step, "elapsed_s": state.elapsed,
        })

    run_loop(state, LoopPlan(config.steps, config.log_every, config.checkpoint_every), take_step, emit=emit, save=save)
    stage.eval()
    head.eval()
    head.noise = 0.0
    seconds = round(state.elapsed, 1)
    base = load_checkpoint(run_dir / "setting3" / "model.pt")
    # The head in head.py's checkpoint format (head_export reads it), the stage beside it.
    save_checkpoint(out_dir / "model.pt", {
        "state_dict": head.state_dict(),
        "head_config": asdict(head.config),
        "train_config": {**base["train_config"], "finetune": asdict(config)},
        "train_s": round(seconds + (base.get("train_s") or 0.0), 1),
        "train_samples": len(train.regions),
    })
    save_checkpoint(out_dir / "stage.pt", {"state_dict": stage.state_dict(), "config": asdict(config), "train_s": seconds})
    write_json(out_dir / "config.json", {**asdict(config), "train_s": seconds, "images": len(images), "regions": len(train.regions)})
    return stage, head


def load_finetuned(out_dir: str | Path) -> tuple[TopStage, MaterialHead]:
    out_dir = Path(out_dir)
    stage = TopStage()
    stage.load_state_dict(load_checkpoint(out_dir / "stage.pt")["state_dict"])
    head, _ = load_head(out_dir / "model.pt")
    return stage.eval(), head


def evaluate_finetuned(run_dir: str | Path, out_dir: str | Path, *, log=print) -> dict:
    """Setting 3 with the tuned stage on the test split, with and without the colour rule (rule tuned on validation)."""
    from training.material.fit import library_arrays, material_colours, rule_probs, scores, tune_rule

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    stage, head = load_finetuned(out_dir)
    D, material_category = library_arrays()
    train = MapSet.load(run_dir / "features_train.npz")
    val = tuned_features(stage, train.split_by_shape()[1])
    test = tuned_features(stage, MapSet.load(run_dir / "features_test.npz"))
    material_lab = material_colours(train.regions, len(D), material_category)
    # What head_export reads from a run directory: the test descriptors (now through the tuned stage),
    # the training descriptors (their colour columns, unchanged, make the floor table) and the colours.
    np.savez(out_dir / "features_test.npz", x=test.x.astype(np.float16), material=test.material, category=test.category,
             kind=test.kind, shape=test.shape, meta=json.dumps(test.meta))
    if not (out_dir / "features_train.npz").exists():
        (out_dir / "features_train.npz").symlink_to((run_dir / "features_train.npz").resolve())
    np.save(out_dir / "material_lab.npy", material_lab)
    rule = tune_rule(head, val, material_category, material_lab, D)
    plain = rule_probs(head, test, material_category, material_lab, 1.0, None).argmax(1)
    ruled = rule_probs(head, test, material_category, material_lab, rule["beta"], rule["sigma"]).argmax(1)
    metrics = {
        "without_colour_rule": scores(plain, test, D, material_category),
        "with_colour_rule": scores(ruled, test, D, material_category),
        "rule": {k: rule[k] for k in ("beta", "sigma", "validation")},
    }
    write_json(out_dir / "rule.json", rule)
    write_json(out_dir / "metrics.json", metrics)
    log(json.dumps(metrics))
    return metrics
