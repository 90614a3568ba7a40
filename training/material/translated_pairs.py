"""The two material predictors fine-tuned on translated pairs (paper section 4.3), on the pretrained backbone.

Training pairs are built as the benchmark's are, from the training half of the seed range
(``BenchmarkConfig(held_out=False)``). The pipeline runs on each as on a user's request (separation, pose,
projection, translation, the photo's own segmentation) and the regions each predictor reads are kept:

* the exemplar predictor P, on the photo P_c: the superpixel pieces of P̂_s, each visible part's region at the
  estimated pose and the photo segmentation's segments. The truth is the dominant true material under the
  region, as in Table 2.
* the projection predictor O, on (Ô_c, O_s): each visible part of the shape. The truth is the material the
  paper's matching gives it (the exemplar's material for its label, else its group's).

Both start from the Setting 3 head and are fine-tuned together: L_class on their own regions plus the
consistency loss L_c between O's prediction for a part and P's for the P̂_s pieces with the part's label.
``consistency=0`` gives Table 2's "no L_c" rows.
"""

from __future__ import annotations

import copy
import json
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from services.pipeline import FRAME, TransferOptions, TransferPipeline
from services.predict import (
    backbone_for,
    backbone_maps,
    head_context,
    head_detail,
    head_frame,
    head_spread,
    input_size,
    region_descriptors,
)
from tmt.eval.benchmark import BenchmarkConfig, build_benchmark, dominant_material, exemplar_truth
from tmt.labels import CATEGORIES
from training.common import save_checkpoint, start_run, write_json
from training.material.head import FeatureSet, load_head, predict_logits, swap_context
from training.material.losses import LossWeights, class_loss, consistency_loss, normalised_distances
from training.material.photo_aug import photo_degrade

BASE_HEAD = "material"  # the Setting 3 head both predictors start from (its descriptors are theirs)
# Kinds of photo region, in the order the pipeline predicts them.
PIECE, AT_POSE, SEGMENT = 0, 1, 2
PREDICTORS = {  # run sub-directory -> Table 2's variant stem
    "exemplar": "material_exemplar",
    "exemplar_nolc": "material_exemplar_nolc",
    "projection": "material_projection",
    "projection_nolc": "material_projection_nolc",
}


@dataclass(frozen=True)
class PairSetConfig:
    pairs_per_group: int = 40  # per category and group: 9 x 40 pairs
    seed: int = 20261223
    categories: tuple[str, ...] = CATEGORIES
    # The photo goes through the camera-like degradation the head's own training views had (photo_aug):
    # fine-tuned on clean renders, the head lost five points on real photos.
    degrade: float = 1.0

    def benchmark(self) -> BenchmarkConfig:
        return BenchmarkConfig(
            pairs_per_group=self.pairs_per_group,
            seed=self.seed,
            categories=self.categories,
            held_out=False,
            robustness_photos=False,
        )


@dataclass(frozen=True)
class PairTuneConfig:
    steps: int = 1500
    pairs_per_batch: int = 24
    lr: float = 1e-4
    weight_decay: float = 1e-4
    consistency: float = 1.0  # the weight of L_c (0: the "no L_c" rows)
    # Rows of the head's own training regions (the `tmt train material` run's) in every step, so the predictors keep
    # what they learnt from photo-like views while they learn the translated pairs' regions.
    replay: int = 256
    feature_noise: float = 0.1
    seed: int = 0
    threads: int = 2
    log_every: int = 100


@dataclass
class PairRegionSet:
    """Every training pair's regions: photo rows for P, projection rows for O, and the links L_c compares."""

    photo_x: np.ndarray  # (R, D) descriptors
    photo_material: np.ndarray  # (R,)
    photo_kind: np.ndarray  # (R,) PIECE | AT_POSE | SEGMENT
    photo_area: np.ndarray  # (R,) pixels at the translation's size
    photo_pair: np.ndarray  # (R,) pair index
    projection_x: np.ndarray  # (K, D)
    projection_material: np.ndarray  # (K,)
    projection_pair: np.ndarray  # (K,)
    links: np.ndarray  # (L, 2) (projection row, photo row): a P̂_s piece with the part's label

    def save(self, path: Path) -> None:
        np.savez_compressed(path, **asdict(self))

    @classmethod
    def load(cls, path: Path) -> PairRegionSet:
        with np.load(path) as d:
            return cls(**{k: d[k] for k in d.files})


def _photo_bytes(pair_dir: Path, rng: np.random.Generator, degrade: float) -> bytes:
    photo = (pair_dir / "photo.png").read_bytes()
    if degrade <= 0:
        return photo
    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(photo, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    degraded, _ = photo_degrade(rgb, rng, degrade)
    return cv2.imencode(".png", cv2.cvtColor(degraded, cv2.COLOR_RGB2BGR))[1].tobytes()


def pair_regions_of(
    pipeline: TransferPipeline, pair_dir: Path, record: dict, rng: np.random.Generator | None = None, degrade: float = 0.0
) -> dict:
    """The regions of one pair, their descriptors and truths (the arrays of ``PairRegionSet`` for one pair)."""
    category = record["category"]
    inference = pipeline.infer(
        _photo_bytes(pair_dir, rng or np.random.default_rng(0), degrade),
        (pair_dir / "shape.glb").read_bytes(),
        TransferOptions(category=category, previews=False),
        photo_name="photo.png",
        shape_name="shape.glb",
    )
    shape, regions, prepared = inference.shape, inference.regions, inference.prepared
    size = inference.translation.segmentation.shape[0]
    true_labels, lookup = exemplar_truth(pair_dir, record, prepared.box, size)
    material_map = lookup[true_labels]

    masks = regions.exemplar_masks + regions.photo_masks + regions.segment_masks
    labels = regions.exemplar_labels + [shape.parts[i].label for i in regions.photo_parts] + regions.segment_labels
    kinds = [PIECE] * len(regions.exemplar) + [AT_POSE] * len(regions.photo_parts) + [SEGMENT] * len(regions.segment_masks)
    keep, truth = [], []
    for i, mask in enumerate(masks):
        material = dominant_material(material_map, mask, int(mask.sum()))
        if material is not None:  # mostly on the object: its dominant true material
            keep.append(i)
            truth.append(material)
    head = pipeline.model(pipeline.exemplar_predictor)
    backbone = backbone_for(head)
    masks, labels, kinds = [masks[i] for i in keep], [labels[i] for i in keep], [kinds[i] for i in keep]
    photo_x = np.zeros((0, head.sidecar["input"]["shape"][1]), np.float32)
    size = input_size(head)  # the side its backbone maps are read at
    if masks:
        context = head_context(head, category, labels, len(masks))
        rgb, object_mask = prepared.framed(head_frame(head) or FRAME)  # the head's own frame
        photo_x = region_descriptors(
            backbone, rgb, masks, context, object_mask, backbone_maps(backbone, rgb, size), size,
            head_detail(head, prepared.box.side), head_spread(head),
        )
    target = record["target"]["parts"]
    projection_labels = regions.projection_labels
    projection_x = np.zeros((0, photo_x.shape[1]), np.float32)
    if regions.projection_masks:
        context = head_context(head, category, projection_labels, len(projection_labels))
        projection_x = region_descriptors(
            backbone, inference.translation.color, regions.projection_masks, context, regions.projection_object, size=size,
            detail=head_detail(head, inference.translation.color.shape[0]), spread=head_spread(head),
        )
    links = [
        (k, r)
        for k, label in enumerate(projection_labels)
        for r, (kind, other) in enumerate(zip(kinds, labels))
        if kind == PIECE and other == label
    ]
    return {
        "photo_x": photo_x.astype(np.float32),
        "photo_material": np.array(truth, np.int64),
        "photo_kind": np.array(kinds, np.int8),
        "photo_area": np.array([int(m.sum()) for m in masks], np.float32),
        "projection_x": projection_x.astype(np.float32),
        "projection_material": np.array([target[i]["material_id"] for i in regions.visible], np.int64),
        "links": np.array(links, np.int64).reshape(-1, 2),
    }


def collect_pair_regions(
    data_dir: Path, records: list[dict], models_dir: Path | None, out: Path, pair_set: PairSetConfig, log=print
) -> PairRegionSet:
    """Runs the pipeline on every pair (once: ``out`` is kept and read back)."""
    if out.exists():
        return PairRegionSet.load(out)
    pipeline = TransferPipeline(models_dir=models_dir, predictors=(BASE_HEAD, BASE_HEAD))  # the regions are the same
    pipeline.load_models()
    rows: dict[str, list] = {k: [] for k in PairRegionSet.__dataclass_fields__}
    n_photo = n_projection = 0
    started = time.perf_counter()
    try:
        for index, record in enumerate(records):
            rng = np.random.default_rng([pair_set.seed, index])
            one = pair_regions_of(pipeline, data_dir / record["pair_id"], record, rng, pair_set.degrade)
            rows["photo_pair"].append(np.full(len(one["photo_x"]), index, np.int32))
            rows["projection_pair"].append(np.full(len(one["projection_x"]), index, np.int32))
            rows["links"].append(one.pop("links") + [n_projection, n_photo])
            n_photo += len(one["photo_x"])
            n_projection += len(one["projection_x"])
            for key, value in one.items():
                rows[key].append(value)
            if log and index % 50 == 49:
                log(f"pair regions: {index + 1} / {len(records)} pairs ({time.perf_counter() - started:.0f} s)")
    finally:
        pipeline.close()
    data = PairRegionSet(**{k: np.concatenate(v) for k, v in rows.items()})
    data.save(out)
    return data


def _held_out(pairs: np.ndarray, every: int = 10) -> np.ndarray:
    return pairs % every == every - 1


def tune_predictors(
    data: PairRegionSet,
    base_checkpoint: Path,
    config: PairTuneConfig,
    D: np.ndarray,
    material_category: np.ndarray,
    replay: FeatureSet | None = None,
    log=None,
):
    """(P, O): copies of the base head fine-tuned on the training pairs' photo and projection rows (and ``replay``,
    the base head's own training regions)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    base, base_ckpt = load_head(base_checkpoint)
    context_noise = float(base_ckpt["train_config"].get("context_noise", 0.0))
    exemplar, projection = copy.deepcopy(base), copy.deepcopy(base)
    for model in (exemplar, projection):
        for member in getattr(model, "members", [model]):
            member.noise = config.feature_noise
    params = [*exemplar.parameters(), *projection.parameters()]
    optimiser = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    Dn = normalised_distances(D)
    weights = LossWeights()
    category = torch.from_numpy(material_category)
    train_pairs = np.unique(data.photo_pair[~_held_out(data.photo_pair)])
    photo_rows = {int(p): np.flatnonzero(data.photo_pair == p) for p in train_pairs}
    projection_rows = {int(p): np.flatnonzero(data.projection_pair == p) for p in train_pairs}
    photo_x, projection_x = torch.from_numpy(data.photo_x), torch.from_numpy(data.projection_x)
    photo_m, projection_m = torch.from_numpy(data.photo_material), torch.from_numpy(data.projection_material)
    area = torch.from_numpy(data.photo_area)
    for step in range(config.steps):
        exemplar.train()
        projection.train()
        chosen = rng.choice(train_pairs, size=min(config.pairs_per_batch, len(train_pairs)), replace=False)
        p_idx = np.concatenate([photo_rows[int(p)] for p in chosen])
        o_idx = np.concatenate([projection_rows[int(p)] for p in chosen])
        lr = config.lr * 0.5 * (1 + np.cos(np.pi * step / config.steps))
        for group in optimiser.param_groups:
            group["lr"] = lr
        p_cat, p_mat, _ = exemplar(photo_x[p_idx])
        o_cat, o_mat, _ = projection(projection_x[o_idx])
        loss_p, _ = class_loss(p_cat, p_mat, category[photo_m[p_idx]], photo_m[p_idx], Dn, weights)
        loss_o, _ = class_loss(o_cat, o_mat, category[projection_m[o_idx]], projection_m[o_idx], Dn, weights)
        loss = loss_p + loss_o
        if replay is not None and config.replay > 0:
            rows = rng.integers(0, len(replay), size=config.replay)
            batch = swap_context(torch.from_numpy(replay.x[rows]), context_noise, rng, replay.layout)
            truth = torch.from_numpy(replay.material[rows])
            for model in (exemplar, projection):
                r_cat, r_mat, _ = model(batch)
                loss = loss + class_loss(r_cat, r_mat, category[truth], truth, Dn, weights)[0]
        l_c = torch.zeros(())
        if config.consistency > 0:
            links = data.links[np.isin(data.links[:, 0], o_idx) & np.isin(data.links[:, 1], p_idx)]
            if len(links):
                o_pos = {int(r): i for i, r in enumerate(o_idx)}
                p_pos = {int(r): i for i, r in enumerate(p_idx)}
                parts = np.unique(links[:, 0])
                part_pos = {int(r): i for i, r in enumerate(parts)}
                probs_o = torch.softmax(o_mat[[o_pos[int(r)] for r in parts]], -1)
                probs_p = torch.softmax(p_mat[[p_pos[int(r)] for r in links[:, 1]]], -1)
                region_part = torch.tensor([part_pos[int(r)] for r in links[:, 0]])
                l_c = consistency_loss(probs_o, probs_p, region_part, area[links[:, 1]], Dn, reduction="mean")
                loss = loss + config.consistency * l_c
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if log is not None and (step % config.log_every == 0 or step == config.steps - 1):
            log({"step": step, "loss": round(loss.item(), 4), "l_p": round(loss_p.item(), 4), "l_o": round(loss_o.item(), 4), "l_c": round(l_c.item(), 4), "lr": lr})
    return exemplar.eval(), projection.eval()


def validation_scores(model, x: np.ndarray, truth: np.ndarray, D: np.ndarray, material_category: np.ndarray) -> dict:
    """Mat-acc and Cat-acc in %, normalised Mat-dis of the plain argmax (no colour rule) on held-out pairs' rows."""
    from tmt.eval.metrics import mean_offdiagonal

    if len(truth) == 0:
        return {"regions": 0}
    predicted = predict_logits(model, x)[1].argmax(-1)
    return {
        "mat_acc": round(100.0 * float((predicted == truth).mean()), 2),
        "cat_acc": round(100.0 * float((material_category[predicted] == material_category[truth]).mean()), 2),
        "mat_dis_normalised": round(float(D[predicted, truth].mean()) / mean_offdiagonal(D), 4),
        "regions": len(truth),
    }


def _save(model, base_ckpt: dict, config: PairTuneConfig, out_dir: Path, rule: Path, seconds: float, samples: int) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    members = getattr(model, "members", None)
    payload = {
        "head_config": base_ckpt["head_config"],
        "train_config": {
            "setting": base_ckpt["train_config"]["setting"],
            "steps": config.steps,
            "pair_finetune": asdict(config),
            "base": base_ckpt["train_config"],
        },
        "train_s": round(seconds, 1),
        "train_samples": samples,
    }
    if members is not None:
        payload["members"] = [m.state_dict() for m in members]
    else:
        payload["state_dict"] = model.state_dict()
    shutil.copy2(rule, out_dir / "rule.json")  # the Setting 3 head's colour rule
    return save_checkpoint(out_dir / "model.pt", payload)


def with_base_head(material_run: Path, models_dir: Path | None, out: Path) -> Path:
    """``models_dir``'s models (linked) with ``material_run``'s Setting 3 head as ``BASE_HEAD``: the pairs' regions
    are described the way the head the predictors start from reads them (its frame, its backbone size), whatever
    head ``models_dir`` ships."""
    from services.models import MODELS_DIR
    from training.material.head_export import export_head

    source = Path(models_dir or MODELS_DIR).resolve()
    out.mkdir(parents=True, exist_ok=True)
    for path in source.iterdir():
        link = out / path.name
        if path.name.startswith(f"{BASE_HEAD}.") or link.exists() or link.is_symlink():
            continue
        link.symlink_to(path)
    export_head(material_run / "setting3" / "model.pt", out / f"{BASE_HEAD}.onnx", run_dir=material_run,
                copy_backbone=False, floors=False)
    return out


def finetune_on_pairs(
    material_run: Path,
    out_dir: Path,
    *,
    pair_set: PairSetConfig,
    config: PairTuneConfig,
    data_dir: Path,
    models_dir: Path | None = None,
    log=print,
) -> dict:
    """Builds (or resumes) the training pairs, collects their regions, trains the four predictors of Table 2
    (skipping those already saved) and writes ``metrics.json`` with their held-out pairs' scores."""
    from training.common import load_checkpoint
    from training.material.fit import library_arrays

    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    records = build_benchmark(pair_set.benchmark(), data_dir, log=None)
    log(f"training pairs: {len(records)} in {data_dir} ({time.perf_counter() - started:.0f} s)")
    regions_path = out_dir / "pair_regions.npz"
    if not regions_path.exists():
        models_dir = with_base_head(material_run, models_dir, out_dir / "models")
    data = collect_pair_regions(data_dir, records, models_dir, regions_path, pair_set, log=log)
    log(f"pair regions: {len(data.photo_x)} photo rows, {len(data.projection_x)} projection rows, {len(data.links)} links")
    D, material_category = library_arrays()
    base_checkpoint = material_run / "setting3" / "model.pt"
    base_ckpt = load_checkpoint(base_checkpoint)
    rule = material_run / "setting3" / "rule.json"
    emit = start_run(out_dir, config.threads, config.seed, log)
    replay = FeatureSet.load(material_run / "features_train.npz") if config.replay > 0 else None
    for weight, suffix in ((config.consistency, ""), (0.0, "_nolc")):
        if all((out_dir / f"{kind}{suffix}" / "model.pt").exists() for kind in ("exemplar", "projection")):
            continue
        run_config = PairTuneConfig(**{**asdict(config), "consistency": weight})
        tuned_started = time.perf_counter()
        tuned = tune_predictors(data, base_checkpoint, run_config, D, material_category, replay=replay, log=emit)
        seconds = time.perf_counter() - tuned_started
        for kind, model in zip(("exemplar", "projection"), tuned):
            samples = len(data.photo_x) if kind == "exemplar" else len(data.projection_x)
            _save(model, base_ckpt, run_config, out_dir / f"{kind}{suffix}", rule, seconds, samples)
    base, _ = load_head(base_checkpoint)
    val_p, val_o = _held_out(data.photo_pair), _held_out(data.projection_pair)
    sets = {
        "exemplar": (data.photo_x[val_p], data.photo_material[val_p]),
        "projection": (data.projection_x[val_o], data.projection_material[val_o]),
    }
    metrics: dict = {"pairs": len(records), "pair_set": asdict(pair_set), "config": asdict(config), "validation": {}}
    for kind, (x, truth) in sets.items():
        rows = {"before": validation_scores(base, x, truth, D, material_category)}
        for suffix, name in (("_nolc", "finetuned"), ("", "finetuned_lc")):
            model, _ = load_head(out_dir / f"{kind}{suffix}" / "model.pt")
            rows[name] = validation_scores(model, x, truth, D, material_category)
        metrics["validation"][kind] = rows
    metrics["seconds"] = round(time.perf_counter() - started, 1)
    write_json(out_dir / "metrics.json", metrics)
    log(json.dumps(metrics["validation"]))
    return metrics
