"""The material network's trainable part: region descriptor -> 128-D embedding -> category and material heads.

Paper section 4.2 on a frozen, pretrained backbone (``backbone.py``, ``features.py``): the
descriptor (multi-depth features pooled under the region's mask and its Lab statistics) is
standardised with the training set's statistics (kept in the network, so the ONNX file takes raw
descriptors), mapped by an MLP to the 128-D perception-aware embedding, and read by the two
heads. Settings 1-3 are the paper's: L_cat + L_mat; + L_dis; metric learning (L_tri + L_sim over
triplets drawn from D) first, then the Setting 2 loss.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from tmt.data.assign import MATERIAL_GROUPS
from tmt.vision.regions import LITE0, DescriptorLayout
from training.common import save_checkpoint, start_run, write_json
from training.loop import LoopPlan, LoopState, run_loop, update
from training.material.losses import (
    LossWeights,
    class_loss,
    metric_loss,
    normalised_distances,
    sample_material_triplets,
)

SETTINGS = {1: "L_cat + L_mat", 2: "L_cat + L_mat + L_dis", 3: "metric (L_tri + L_sim), then L_cat + L_mat + L_dis"}


@dataclass(frozen=True)
class HeadConfig:
    in_dim: int = 502
    hidden: int = 512
    embed_dim: int = 128
    head_hidden: int = 256
    dropout: float = 0.2
    n_categories: int = 5
    n_materials: int = 600


@dataclass(frozen=True)
class HeadTrainConfig:
    setting: int = 3
    steps: int = 6000
    metric_fraction: float = 0.2
    batch_size: int = 256
    metric_batch_size: int = 96  # a multiple of 3: whole triplets; B^A is searched over its B^3 triples
    metric_lr: float = 0.01  # SGD with momentum, as the paper's metric stage
    class_lr: float = 1e-3  # Adam
    weight_decay: float = 1e-4
    feature_noise: float = 0.1  # Gaussian noise on the standardised descriptor, a regulariser
    # Share of training regions whose part group is swapped for another that the same place can have. At run time the
    # group comes from the shape's label that P̂_s puts on the photo, not from the photographed object: a sofa's
    # fabric back read through a spindle-back shape is "slats", which the world only ever made of wood, metal or
    # plastic. Without the swap the head learns that a group rules out categories whatever the pixels show.
    context_noise: float = 0.0
    # Share of training regions whose shallow maps' columns (``DescriptorLayout.texture``) are set to the training
    # mean: a real photo's fine texture is where it differs most from the world's (dark velvet reads as leather from
    # those columns alone, docs/ablations.md), so the head should not need them to decide.
    texture_dropout: float = 0.0
    weights: LossWeights = field(default_factory=LossWeights)
    triplets_per_reference: int = 8
    seed: int = 0
    threads: int = 2
    log_every: int = 200


def _mlp(c_in: int, hidden: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, c_out))


class MaterialHead(nn.Module):
    """(B, in_dim) raw region descriptors -> category logits (B, 5), material logits (B, 600), embedding (B, 128)."""

    def __init__(self, config: HeadConfig, mean: np.ndarray | None = None, std: np.ndarray | None = None) -> None:
        super().__init__()
        self.config = config
        self.register_buffer("mean", torch.as_tensor(mean if mean is not None else np.zeros(config.in_dim), dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std if std is not None else np.ones(config.in_dim), dtype=torch.float32))
        self.noise = 0.0
        self.texture_dropout = 0.0
        self.texture = LITE0.texture  # the descriptors' texture columns (train_head sets its set's)
        self.trunk = nn.Sequential(
            nn.Linear(config.in_dim, config.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, config.hidden),
            nn.ReLU(inplace=True),
        )
        self.embed = nn.Linear(config.hidden, config.embed_dim)  # the paper's feature-mapping FC
        self.category_head = _mlp(config.embed_dim, config.head_hidden, config.n_categories)
        self.material_head = _mlp(config.embed_dim, config.head_hidden, config.n_materials)

    def metric_parameters(self) -> list[nn.Parameter]:
        return [*self.trunk.parameters(), *self.embed.parameters()]

    def forward(self, region: torch.Tensor):
        z = (region - self.mean) / self.std
        if self.training and self.noise > 0:
            z = z + self.noise * torch.randn_like(z)
        if self.training and self.texture_dropout > 0:
            dropped = torch.rand(len(z), 1, device=z.device) < self.texture_dropout
            z = torch.cat([torch.where(dropped, 0.0, z[:, self.texture]), z[:, self.texture.stop :]], dim=1)
        embedding = self.embed(self.trunk(z))
        return self.category_head(embedding), self.material_head(embedding), embedding


class HeadEnsemble(nn.Module):
    """Heads trained alike from different seeds, read as one: their logits and embeddings averaged.

    Two heads trained alike disagree on a real photo's part often enough to move the real-photo score by
    five points (docs/ablations.md); their average is steadier than either and costs a few matrix products.
    """

    def __init__(self, members: list[MaterialHead]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)
        self.config = members[0].config

    def forward(self, region: torch.Tensor):
        outs = [member(region) for member in self.members]
        return tuple(torch.stack([o[k] for o in outs]).mean(0) for k in range(3))


@dataclass
class FeatureSet:
    x: np.ndarray  # (N, D) float32 descriptors
    material: np.ndarray  # (N,) int64
    category: np.ndarray  # (N,) int64
    shape: np.ndarray  # (N,) int32, shape index within the split
    kind: np.ndarray  # (N,) int8: 0 whole part, 1 superpixel piece
    meta: dict = field(default_factory=dict)  # features.build_features' record (config, split, data)

    @classmethod
    def load(cls, path: str | Path) -> FeatureSet:
        d = np.load(path)
        meta = json.loads(str(d["meta"])) if "meta" in d else {}
        return cls(d["x"].astype(np.float32), d["material"], d["category"], d["shape"], d["kind"], meta)

    def subset(self, keep: np.ndarray) -> FeatureSet:
        return FeatureSet(
            self.x[keep], self.material[keep], self.category[keep], self.shape[keep], self.kind[keep], self.meta
        )

    def held_out(self, every: int = 10) -> np.ndarray | None:
        """The regions of every ``every``-th shape (validation: unseen shapes); None when a build is too small
        to hold shapes out, and validation uses the training regions."""
        val = self.shape % every == every - 1
        return val if val.any() else None

    def split_by_shape(self, every: int = 10) -> tuple[FeatureSet, FeatureSet]:
        """(train, validation): every ``every``-th shape is held out, so validation has unseen shapes."""
        val = self.held_out(every)
        return (self, self) if val is None else (self.subset(~val), self.subset(val))

    def __len__(self) -> int:
        return len(self.material)

    @property
    def backbone(self) -> str:
        """The backbone variant the descriptors were read with (records older than the choice: lite0)."""
        return self.meta.get("config", {}).get("backbone", "lite0")

    @property
    def layout(self) -> DescriptorLayout:
        """Where the blocks sit in these descriptors: the backbone they were computed with and whether the maps'
        spreads were pooled too decide."""
        return DescriptorLayout.of(self.backbone, self.meta.get("config", {}).get("spread", False))


# The groups a shape's label can put on a photographed part made another way: a sofa's padded back read as a
# spindle-back chair's slats, a leather arm as a wooden armrest, a padded headboard as the bed's frame. Hardware,
# mattresses, pillows and blankets are what they are whichever shape is dressed.
SWAPPABLE = {"chair": ("upholstery", "slats", "frame"), "table": ("top", "cabinet", "frame"), "bed": ("headboard", "frame")}


def _swap_targets() -> list[np.ndarray]:
    """For each part group, the indices of the groups it may be swapped for (none for a fixed group)."""
    index = {g: i for i, g in enumerate(MATERIAL_GROUPS)}
    out = []
    for group in MATERIAL_GROUPS:
        category, name = group.split("/")
        peers = SWAPPABLE.get(category, ())
        out.append(np.array([index[f"{category}/{p}"] for p in peers if p != name] if name in peers else [], np.int64))
    return out


SWAP_TARGETS = _swap_targets()


def swap_context(
    x: torch.Tensor, share: float, rng: np.random.Generator, layout: DescriptorLayout = LITE0
) -> torch.Tensor:
    """A copy of a batch of raw descriptors with ``share`` of the part contexts moved to another group of their
    category that the same place in a piece can have (``SWAPPABLE``; ``HeadTrainConfig.context_noise``). Regions
    without a context or of a fixed group keep theirs."""
    columns = layout.context
    context = x[:, columns]
    rows = np.flatnonzero((context.sum(1) > 0).numpy() & (rng.random(len(x)) < share))
    if len(rows) == 0:
        return x
    x = x.clone()
    for row in rows:
        targets = SWAP_TARGETS[int(context[row].argmax())]
        if len(targets):
            x[row, columns] = 0.0
            x[row, columns.start + int(rng.choice(targets))] = 1.0
    return x


def cosine_lr(step: int, start: int, end: int, base: float) -> float:
    """Cosine decay from ``base`` at ``start`` to 5 % of it at ``end``."""
    t = (step - start) / max(end - start, 1)
    return base * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * t)))


@torch.no_grad()
def predict_logits(model: MaterialHead, x: np.ndarray, batch: int = 4096) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    model.eval()
    outs = [model(torch.from_numpy(x[i : i + batch])) for i in range(0, len(x), batch)]
    return tuple(np.concatenate([o[k].numpy() for o in outs]) for k in range(3))


def train_head(
    train_set: FeatureSet,
    out_dir: str | Path,
    config: HeadTrainConfig,
    D: np.ndarray,
    material_categories: np.ndarray,
    *,
    head_config: HeadConfig | None = None,
    log=None,
) -> MaterialHead:
    """Train one Setting on ``train_set``; writes ``train.log`` and ``model.pt`` in ``out_dir``."""
    out_dir = Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)
    head_config = head_config or HeadConfig(in_dim=train_set.x.shape[1], n_materials=len(D))
    mean, std = train_set.x.mean(0), train_set.x.std(0) + 1e-3
    model = MaterialHead(head_config, mean, std)
    model.noise = config.feature_noise
    model.texture_dropout = config.texture_dropout
    rng = np.random.default_rng(config.seed)
    x_all = torch.from_numpy(train_set.x)
    material_all = torch.from_numpy(train_set.material)
    category_all = torch.from_numpy(train_set.category)
    Dn = normalised_distances(D)
    weights = config.weights
    n_metric = round(config.steps * config.metric_fraction) if config.setting == 3 else 0
    by_material = {int(m): np.flatnonzero(train_set.material == m) for m in np.unique(train_set.material)}
    layout = train_set.layout
    model.texture = layout.texture
    has_context = layout.carries_context(train_set.x.shape[1])
    if n_metric:
        triplets = sample_material_triplets(
            D, material_categories, materials=np.array(sorted(by_material)), per_reference=config.triplets_per_reference, rng=rng
        )
    # The metric stage trains the embedding with SGD; the class stage (from step n_metric) everything with Adam.
    optimiser = torch.optim.SGD(model.metric_parameters(), lr=config.metric_lr, momentum=0.9) if n_metric else None

    def take_step(step: int) -> dict[str, float]:
        nonlocal optimiser
        model.train()
        metric = step < n_metric
        if step == n_metric:
            optimiser = torch.optim.Adam(model.parameters(), lr=config.class_lr, weight_decay=config.weight_decay)
        if metric:
            chosen = triplets[rng.integers(0, len(triplets), size=config.metric_batch_size // 3)].reshape(-1)
            idx = torch.from_numpy(np.array([rng.choice(by_material[int(m)]) for m in chosen]))
            lr = cosine_lr(step, 0, n_metric, config.metric_lr)
        else:
            idx = torch.from_numpy(rng.integers(0, len(train_set), size=config.batch_size))
            lr = cosine_lr(step, n_metric, config.steps, config.class_lr)
        for group in optimiser.param_groups:
            group["lr"] = lr
        batch = x_all[idx]
        if config.context_noise > 0 and has_context:
            batch = swap_context(batch, config.context_noise, rng, layout)
        cat_logits, mat_logits, embedding = model(batch)
        if metric:
            # B^A: the batch's own triplets (rows 3k, 3k+1, 3k+2), which are triplets of A^M by construction.
            # Searching all B^3 index triples for more costs more than the step itself on these CPUs.
            pairs = torch.arange(len(idx)).reshape(-1, 3)
            loss, terms = metric_loss(embedding, pairs, weights)
        else:
            loss, terms = class_loss(
                cat_logits, mat_logits, category_all[idx], material_all[idx], Dn, weights, use_distance=config.setting != 1
            )
        update(optimiser, loss)
        return {"loss": loss.item(), **terms, "metric_stage": float(metric), "lr": lr}

    # A head trains in minutes from the descriptors, so a run is not checkpointed: an interrupted one starts again.
    state = LoopState()
    run_loop(state, LoopPlan(config.steps, config.log_every, config.steps), take_step, emit=emit, save=lambda: None)
    train_s = round(state.elapsed, 1)
    model.eval()
    save_checkpoint(
        out_dir / "model.pt",
        {
            "state_dict": model.state_dict(),
            "head_config": asdict(head_config),
            "train_config": {**asdict(config), "weights": config.weights.to_dict()},
            "train_s": train_s,
            "train_samples": len(train_set),
        },
    )
    write_json(out_dir / "config.json", {"setting": config.setting, "steps": config.steps, "train_s": train_s})
    return model


def train_ensemble(
    train_set: FeatureSet,
    out_dir: str | Path,
    config: HeadTrainConfig,
    D: np.ndarray,
    material_categories: np.ndarray,
    *,
    members: int,
    log=None,
) -> MaterialHead | HeadEnsemble:
    """``members`` heads with seeds ``config.seed``, ``config.seed + 1``, ... (each in ``member{k}/``, resumed
    when there), kept together in ``out_dir/model.pt``. One member is ``train_head`` itself."""
    out_dir = Path(out_dir)
    if members == 1:
        return train_head(train_set, out_dir, config, D, material_categories, log=log)
    heads, checkpoints = [], []
    for k in range(members):
        member_dir = out_dir / f"member{k}"
        if not (member_dir / "model.pt").exists():
            train_head(train_set, member_dir, replace(config, seed=config.seed + k), D, material_categories, log=log)
        head, ckpt = load_head(member_dir / "model.pt")
        heads.append(head)
        checkpoints.append(ckpt)
    first = checkpoints[0]
    save_checkpoint(
        out_dir / "model.pt",
        {
            "members": [c["state_dict"] for c in checkpoints],
            "head_config": first["head_config"],
            "train_config": {**first["train_config"], "members": members},
            "train_s": round(sum(c.get("train_s", 0.0) for c in checkpoints), 1),
            "train_samples": first.get("train_samples"),
        },
    )
    write_json(out_dir / "config.json", {"setting": config.setting, "steps": config.steps, "members": members})
    return HeadEnsemble(heads).eval()


def load_head(path: str | Path) -> tuple[MaterialHead | HeadEnsemble, dict]:
    """A head or, for a checkpoint of several members (``train_ensemble``), their ensemble."""
    from training.common import load_checkpoint

    ckpt = load_checkpoint(path)
    config = HeadConfig(**ckpt["head_config"])

    def head(state: dict) -> MaterialHead:
        model = MaterialHead(config)
        model.load_state_dict(state)
        return model.eval()

    if "members" in ckpt:
        return HeadEnsemble([head(state) for state in ckpt["members"]]).eval(), ckpt
    return head(ckpt["state_dict"]), ckpt


load_model = load_head  # the name ``tmt bench models`` looks up in each training module
