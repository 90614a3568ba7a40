"""Fine-tune the material network on translated image pairs (paper section 4.3, "Material transfer").

Two predictors start from the pre-trained material network (``runs/material/model.pt``):

* ``exemplar`` sees (P_c, P̂_s): the exemplar photo with the translated segmentation. Its samples
  are SLIC superpixels of P_c intersected with P̂_s (``services.oversegment.material_regions``,
  exactly the pipeline's regions); a region's ground truth is the dominant TRUE material under it
  (P_s label ids -> the exemplar's part -> material map in ``pair.json``).
* ``projection`` sees (Ô_c, O_s): the translated colour with the target's projection. One sample per
  label visible in O_s (mask = O_s == label); its ground truth is the material ``pair.json`` gave B's
  parts of that label (the exemplar's for matched labels, else its group's or B's own: the
  ``source`` recorded in ``pair.json``).

Loss: for each predictor L_cat + L_mat + L_dis (Setting 2, ``losses.class_loss``), plus the
consistency loss L_c (``losses.consistency_loss``): within a pair, for each label present both in
O_s and among the exemplar regions, the expected perceptual distance between the projection
predictor's prediction for the label and the exemplar predictor's predictions for the label's
regions, area-weighted. Both predictors receive L_c's gradient. ``use_consistency=False`` drops it
(the paper's Table 2 ablation).

Ô_c and P̂_s come from the category's translation ONNX run exactly as the pipeline runs it
(``services.translation.translate``); they are cached per pair as ``.npz`` under
``out_dir/cache/`` (keyed by the ONNX file's sha256), so a resumed run does not recompute them.
Network inputs are framed and normalised exactly as ``services.predict.predict_regions`` does
(P_c framed with its own mask; Ô_c with the projection's mask), from the sidecar the export will
write for the init checkpoint.

Outputs in ``out_dir``: ``train.log``, ``checkpoints/last.pt`` (both predictors + optimiser, for
resume), ``exemplar/model.pt`` and ``projection/model.pt`` (the ``tmt train material`` checkpoint
format, so ``tmt export material`` takes them), ``metrics.json``.

Departures from the paper, and why:

* The paper fine-tunes the projection predictor only on matched labels and, for unmatched ones,
  takes as ground truth the library material nearest the prediction; here the ground truth is the
  material the pair builder actually rendered into O_c (``projection_sources`` restricts the
  sources used; default all).
* L_c's weight is not given in the paper; ``consistency_weight`` (default 1) multiplies L_c with
  the normalised D of L_dis, averaged over the pairs of a batch (the paper sums over parts).
* No augmentation; Adam with constant lr after a short warm-up.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from training.common import (
    load_checkpoint,
    save_checkpoint,
    start_run,
    write_json,
)
from training.material.dataset import CROP_FILL, NORM_MEAN, NORM_STD
from training.material.losses import LossWeights, class_loss, consistency_loss, normalised_distances
from training.material.train import CHECKPOINT_FORMAT, TrainConfig, load_model, material_vocabulary

PREDICTORS = ("exemplar", "projection")
MIN_LABEL_PIXELS = 12  # the pipeline's visibility threshold for projection parts


@dataclass(frozen=True)
class FinetuneConfig:
    steps: int = 1000
    batch_size: int = 4  # pairs per step; each contributes all its projection samples and its regions
    max_regions: int = 24  # exemplar regions per pair per step (a random subset when more)
    lr: float = 1e-4
    warmup_steps: int = 20
    weights: LossWeights = field(default_factory=LossWeights)
    dis_normalise: str = "mean"
    use_consistency: bool = True
    consistency_weight: float = 1.0
    projection_sources: tuple[str, ...] = ("label", "group", "own")
    n_segments: int = 120  # SLIC, as services.oversegment.superpixels
    checkpoint_every: int = 100
    log_every: int = 10
    seed: int = 0
    threads: int | None = 1
    device: str = "auto"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["projection_sources"] = list(self.projection_sources)
        return d


# --------------------------------------------------------------------------- preprocessing


def material_sidecar(ckpt: dict) -> dict:
    """The parts of the export sidecar that ``services.predict`` reads, for a material checkpoint."""
    from tmt.materials import CATEGORIES

    config = TrainConfig.from_dict(ckpt["train_config"])
    return {
        "input_size": config.model.input_size,
        "normalisation": {"mean": list(NORM_MEAN), "std": list(NORM_STD)},
        "preprocessing": {"padding": config.padding, "crop_margin": config.padding, "crop_fill": CROP_FILL},
        "categories": list(CATEGORIES),
        "materials": ckpt["materials"],
    }


def frame_regions(sidecar: dict, rgb: np.ndarray, object_mask: np.ndarray, region_masks: list[np.ndarray]):
    """``services.predict.predict_regions``' preprocessing: (crop rgb (S, S, 3) uint8, masks (R, S, S) bool)."""
    from services.preprocess import framed
    from tmt.vision.crop import crop_resize, object_box

    size = int(sidecar["input_size"])
    stacked = np.stack([object_mask, *region_masks], axis=-1).astype(np.uint8)
    crop_rgb, _ = framed(rgb, object_mask, sidecar)
    prep = sidecar.get("preprocessing", {})
    box = object_box(object_mask, prep.get("crop_margin", prep.get("padding")))
    masks = crop_resize(stacked, box, size, nearest=True).reshape(size, size, -1)[..., 1:]
    return crop_rgb, np.moveaxis(masks > 0, -1, 0)


def region_inputs(sidecar: dict, crop_rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(R, 4, S, S) float32 network inputs, as ``predict_regions`` normalises them."""
    from services.preprocess import normalise

    return np.stack([normalise(crop_rgb, sidecar, m) for m in masks]) if len(masks) else np.zeros(
        (0, 4, crop_rgb.shape[0], crop_rgb.shape[1]), np.float32
    )


# --------------------------------------------------------------------------- samples


@dataclass
class PairSamples:
    pair_id: str
    category: str
    split: str
    ex_rgb: np.ndarray  # (S, S, 3) uint8 framed P_c
    ex_masks: np.ndarray  # (R, S, S) bool framed region masks
    ex_label: np.ndarray  # (R,) P̂_s label of each region
    ex_area: np.ndarray  # (R,) region area (pixels at translation resolution)
    ex_material: np.ndarray  # (R,) head index of the dominant true material
    ex_share: np.ndarray  # (R,) share of the region's labelled pixels that have that material
    pr_rgb: np.ndarray  # framed Ô_c
    pr_masks: np.ndarray  # (K, S, S)
    pr_label: np.ndarray  # (K,)
    pr_material: np.ndarray  # (K,)
    pr_source: list[str]


def _read(path: Path, color: bool = False) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"could not read {path}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if color else image


def label_materials(parts: dict) -> dict[int, int]:
    """label id -> material id (the majority over the label's parts)."""
    votes: dict[int, dict[int, int]] = {}
    for part in parts.values():
        v = votes.setdefault(int(part["label_id"]), {})
        v[int(part["material_id"])] = v.get(int(part["material_id"]), 0) + 1
    return {k: max(v, key=lambda m: (v[m], -m)) for k, v in votes.items()}


def label_sources(parts: dict) -> dict[int, str]:
    return {int(p["label_id"]): p.get("source", "own") for p in parts.values()}


def translated(pair_dir: Path, model, cache_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(Ô_c (S, S, 3) uint8, P̂_s (S, S) uint8) for a pair, from the cache or the translation model."""
    from services.translation import translate

    cache = cache_dir / f"{pair_dir.name}.npz"
    if cache.exists():
        with np.load(cache) as z:
            if str(z["model_sha256"]) == model.sha256:
                return z["color"], z["segmentation"]
    p_c = _read(pair_dir / "P_c.png", color=True)
    p_mask = _read(pair_dir / "P_mask.png") > 0
    o_s = _read(pair_dir / "O_s.png")
    t = translate(model, o_s, p_c, p_mask)
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, color=t.color, segmentation=t.segmentation, model_sha256=np.array(model.sha256))
    tmp.replace(cache)
    return t.color, t.segmentation


def pair_samples(
    pair_dir: Path,
    color: np.ndarray,
    segmentation: np.ndarray,
    sidecar: dict,
    head_index: dict[int, int],
    *,
    n_segments: int = 120,
    split: str = "train",
    category: str = "",
) -> PairSamples:
    """Both predictors' samples for one pair, given its translation (Ô_c, P̂_s)."""
    from services.oversegment import material_regions, superpixels

    info = json.loads((pair_dir / "pair.json").read_text())
    size = segmentation.shape[0]
    # As the pipeline: the photo and its mask at the translation's resolution.
    p_c = _read(pair_dir / "P_c.png", color=True)
    p_s = _read(pair_dir / "P_s.png")
    p_mask = _read(pair_dir / "P_mask.png") > 0
    o_s = _read(pair_dir / "O_s.png")
    if p_c.shape[0] != size:
        p_c = cv2.resize(p_c, (size, size), interpolation=cv2.INTER_AREA)
        p_mask = cv2.resize(p_mask.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST) > 0
    if p_s.shape[0] != size:
        p_s = cv2.resize(p_s, (size, size), interpolation=cv2.INTER_NEAREST)
    if o_s.shape[0] != size:
        o_s = cv2.resize(o_s, (size, size), interpolation=cv2.INTER_NEAREST)

    # Exemplar pair: superpixels of P_c meet P̂_s; the dominant true material is the ground truth.
    ex_map = label_materials(info["exemplar"]["parts"])
    true_material = np.full(p_s.shape, -1, np.int64)
    for label_id, material in ex_map.items():
        true_material[p_s == label_id] = material
    segments = superpixels(p_c, p_mask, n_segments=n_segments)
    regions = material_regions(segments, segmentation)
    kept, ex_label, ex_area, ex_material, ex_share = [], [], [], [], []
    for region in regions:
        under = true_material[region.mask]
        under = under[under >= 0]
        if len(under) == 0:
            continue
        ids, counts = np.unique(under, return_counts=True)
        best = int(np.argmax(counts))
        kept.append(region.mask)
        ex_label.append(region.label_id)
        ex_area.append(region.area)
        ex_material.append(head_index[int(ids[best])])
        ex_share.append(counts[best] / counts.sum())
    ex_rgb, ex_masks = frame_regions(sidecar, p_c, p_mask, kept)

    # Projection pair: one sample per label visible in O_s; B's material for that label.
    tg_map = label_materials(info["target"]["parts"])
    tg_source = label_sources(info["target"]["parts"])
    pr_masks, pr_label, pr_material, pr_source = [], [], [], []
    for label_id in np.unique(o_s[o_s > 0]).tolist():
        mask = o_s == label_id
        if mask.sum() < MIN_LABEL_PIXELS or label_id not in tg_map:
            continue
        pr_masks.append(mask)
        pr_label.append(label_id)
        pr_material.append(head_index[tg_map[label_id]])
        pr_source.append(tg_source[label_id])
    pr_rgb, pr_masks_f = frame_regions(sidecar, color, o_s > 0, pr_masks)
    return PairSamples(
        pair_id=pair_dir.name,
        category=category,
        split=split,
        ex_rgb=ex_rgb,
        ex_masks=ex_masks,
        ex_label=np.array(ex_label, np.int64),
        ex_area=np.array(ex_area, np.float32),
        ex_material=np.array(ex_material, np.int64),
        ex_share=np.array(ex_share, np.float32),
        pr_rgb=pr_rgb,
        pr_masks=pr_masks_f,
        pr_label=np.array(pr_label, np.int64),
        pr_material=np.array(pr_material, np.int64),
        pr_source=pr_source,
    )


def load_samples(
    data_dirs: list[Path],
    sidecar: dict,
    head_index: dict[int, int],
    models_dir: str | Path,
    cache_dir: Path,
    *,
    n_segments: int = 120,
    log: Callable[[dict], None] | None = None,
) -> list[PairSamples]:
    """Every pair of every directory (both splits), translations cached under ``cache_dir/<category>/``."""
    from services.models import load_model as load_onnx

    out = []
    for data_dir in data_dirs:
        manifest = json.loads((data_dir / "manifest.json").read_text())
        category = manifest["config"]["category"]
        split = json.loads((data_dir / "split.json").read_text())
        model = load_onnx(f"translation_{category}", models_dir, threads=1)
        started, n = time.perf_counter(), 0
        for name in ("train", "test"):
            for pair_id in split[name]:
                pair_dir = data_dir / pair_id
                if not (pair_dir / "pair.json").exists():
                    continue
                color, seg = translated(pair_dir, model, cache_dir / category)
                out.append(
                    pair_samples(
                        pair_dir, color, seg, sidecar, head_index, n_segments=n_segments, split=name, category=category
                    )
                )
                n += 1
        if log:
            log({"event": "samples", "data_dir": str(data_dir), "pairs": n, "s": round(time.perf_counter() - started, 2)})
    return out


# --------------------------------------------------------------------------- training


def _inputs(sidecar: dict, rgb: np.ndarray, masks: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(region_inputs(sidecar, rgb, masks))


def _step_batch(pairs: list[PairSamples], config: FinetuneConfig, rng: np.random.Generator, sidecar: dict, projection_ok):
    """Inputs/targets for both predictors and the L_c bookkeeping for one step's pairs."""
    ex_x, ex_m, pr_x, pr_m = [], [], [], []
    groups = []  # per pair: (projection rows, exemplar rows, region_part, area)
    n_ex = n_pr = 0
    for s in pairs:
        r = np.arange(len(s.ex_material))
        if len(r) > config.max_regions:
            r = np.sort(rng.choice(r, size=config.max_regions, replace=False))
        k = np.array([i for i in range(len(s.pr_material)) if projection_ok(s.pr_source[i])], np.int64)
        if len(r):
            ex_x.append(_inputs(sidecar, s.ex_rgb, s.ex_masks[r]))
            ex_m.append(s.ex_material[r])
        if len(k):
            pr_x.append(_inputs(sidecar, s.pr_rgb, s.pr_masks[k]))
            pr_m.append(s.pr_material[k])
        # L_c: labels that are both projection samples and exemplar regions.
        labels = s.ex_label[r]
        common = [j for j, lab in enumerate(s.pr_label[k]) if (labels == lab).any()]
        if common:
            part_of = {int(s.pr_label[k][j]): c for c, j in enumerate(common)}
            rows = [i for i, lab in enumerate(labels) if int(lab) in part_of]
            groups.append(
                (
                    n_pr + np.array(common),
                    n_ex + np.array(rows),
                    np.array([part_of[int(labels[i])] for i in rows]),
                    s.ex_area[r][rows],
                )
            )
        n_ex += len(r)
        n_pr += len(k)
    cat = lambda xs: torch.cat(xs) if xs else None
    arr = lambda xs: torch.from_numpy(np.concatenate(xs)) if xs else None
    return (cat(ex_x), arr(ex_m)), (cat(pr_x), arr(pr_m)), groups


@torch.no_grad()
def evaluate_samples(model, pairs: list[PairSamples], which: str, sidecar: dict, D: np.ndarray, material_category, device) -> dict | None:
    """Mat-acc, Cat-acc (argmax of each head) and Mat-dis (mean raw D, predicted vs true) for one predictor's samples."""
    pm, pc, gt = [], [], []
    was = model.training
    model.eval()
    for s in pairs:
        rgb, masks, mats = (s.ex_rgb, s.ex_masks, s.ex_material) if which == "exemplar" else (s.pr_rgb, s.pr_masks, s.pr_material)
        for start in range(0, len(mats), 64):
            x = _inputs(sidecar, rgb, masks[start : start + 64]).to(device)
            cat_logits, mat_logits, _ = model(x)
            pm.append(mat_logits.argmax(-1).cpu().numpy())
            pc.append(cat_logits.argmax(-1).cpu().numpy())
        gt.append(mats)
    model.train(was)
    if not gt or sum(len(g) for g in gt) == 0:
        return None
    pm, pc, gt = np.concatenate(pm), np.concatenate(pc), np.concatenate(gt)
    return {
        "samples": len(gt),
        "mat_acc": float((pm == gt).mean()),
        "cat_acc": float((pc == material_category[gt]).mean()),
        "mat_dis": float(np.asarray(D)[pm, gt].mean()),
    }


def _config_hash(d: dict) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def finetune(
    data_dirs,
    out_dir,
    *,
    init: str | Path = "runs/material/model.pt",
    models_dir: str | Path = "models",
    steps: int | None = None,
    batch_size: int | None = None,
    seed: int = 0,
    use_consistency: bool = True,
    config: FinetuneConfig | None = None,
    threads: int | None = None,
    library=None,
    log: Callable[[dict], None] | None = print,
) -> dict:
    """Fine-tune (or resume) both predictors into ``out_dir``; returns the summary also written to ``metrics.json``."""
    from dataclasses import replace

    from tmt.materials import CATEGORIES

    config = config or FinetuneConfig()
    overrides = {"seed": seed, "use_consistency": use_consistency}
    if steps is not None:
        overrides["steps"] = steps
    if batch_size is not None:
        overrides["batch_size"] = batch_size
    if threads is not None:
        overrides["threads"] = threads
    config = replace(config, **overrides)
    data_dirs = [Path(d) for d in (data_dirs if isinstance(data_dirs, (list, tuple)) else [data_dirs])]
    out_dir = Path(out_dir)
    emit = start_run(out_dir, config.threads, config.seed, log)

    if library is None:
        from tmt.materials import load_library

        library = load_library()
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if config.device == "auto" else config.device)
    init_model, init_ckpt = load_model(init)
    if "materials" not in init_ckpt:
        init_ckpt["materials"] = material_vocabulary(library)
    sidecar = material_sidecar(init_ckpt)
    ids = list(init_ckpt["materials"]["ids"])
    head_index = {int(m): i for i, m in enumerate(ids)}
    material_category = np.array([CATEGORIES.index(c) for c in init_ckpt["materials"]["categories"]], np.int64)
    D_full = np.asarray(library.distances())
    D = D_full[np.ix_(ids, ids)]
    D_loss = normalised_distances(D, config.dis_normalise).to(device)
    mat_cat_t = torch.from_numpy(material_category).to(device)

    samples = load_samples(data_dirs, sidecar, head_index, models_dir, out_dir / "cache", n_segments=config.n_segments, log=emit)
    train_pairs = [s for s in samples if s.split == "train"]
    test_pairs = [s for s in samples if s.split == "test"]
    if not train_pairs:
        raise ValueError(f"no training pairs in {', '.join(map(str, data_dirs))}")
    projection_ok = lambda src: src in config.projection_sources

    models = {}
    for name in PREDICTORS:
        m, _ = load_model(init)
        models[name] = m.to(device).train()
    params = [p for m in models.values() for p in m.parameters()]
    optimizer = torch.optim.Adam(params, lr=config.lr)
    run_key = {
        "finetune_config": config.to_dict(),
        "init": str(Path(init).resolve()),
        "data_dirs": [str(d.resolve()) for d in data_dirs],
    }
    ckpt_path = out_dir / "checkpoints" / "last.pt"
    step, elapsed = 0, 0.0
    if ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if ckpt["run_key"] != run_key:
            raise ValueError(f"{ckpt_path} was written with another config; use another out_dir to start afresh")
        for name in PREDICTORS:
            models[name].load_state_dict(ckpt["models"][name])
        optimizer.load_state_dict(ckpt["optimizer"])
        step, elapsed = int(ckpt["step"]), float(ckpt["elapsed_s"])
        emit({"event": "resume", "step": step})
    else:
        emit(
            {
                "event": "start",
                "device": str(device),
                "steps": config.steps,
                "use_consistency": config.use_consistency,
                "train_pairs": len(train_pairs),
                "test_pairs": len(test_pairs),
                "exemplar_samples": int(sum(len(s.ex_material) for s in train_pairs)),
                "projection_samples": int(sum(len(s.pr_material) for s in train_pairs)),
            }
        )

    def checkpoint() -> None:
        save_checkpoint(
            ckpt_path,
            {
                "format": CHECKPOINT_FORMAT,
                "run_key": run_key,
                "models": {n: m.state_dict() for n, m in models.items()},
                "optimizer": optimizer.state_dict(),
                "step": step,
                "elapsed_s": elapsed,
            },
        )

    window: dict[str, list[float]] = {}
    window_start, window_steps = time.perf_counter(), 0
    while step < config.steps:
        lr = config.lr * min(1.0, (step + 1) / (config.warmup_steps + 1))
        for group in optimizer.param_groups:
            group["lr"] = lr
        t0 = time.perf_counter()
        rng = np.random.default_rng([config.seed, 3, step])
        chosen = rng.choice(len(train_pairs), size=config.batch_size, replace=len(train_pairs) < config.batch_size)
        (ex_x, ex_m), (pr_x, pr_m), groups = _step_batch([train_pairs[i] for i in chosen], config, rng, sidecar, projection_ok)
        loss = torch.zeros((), device=device)
        terms: dict[str, float] = {}
        probs = {}
        for name, x, m in (("exemplar", ex_x, ex_m), ("projection", pr_x, pr_m)):
            if x is None:
                continue
            x, m = x.to(device), m.to(device)
            cat_logits, mat_logits, _ = models[name](x)
            l, t = class_loss(cat_logits, mat_logits, mat_cat_t[m], m, D_loss, config.weights, use_distance=True)
            loss = loss + l
            terms.update({f"{name[:2]}_{k}": v for k, v in t.items()})
            probs[name] = mat_logits.softmax(-1)
        if config.use_consistency and groups and len(probs) == 2:
            l_c = torch.stack(
                [
                    consistency_loss(
                        probs["projection"][torch.from_numpy(pr_rows).to(device)],
                        probs["exemplar"][torch.from_numpy(ex_rows).to(device)],
                        torch.from_numpy(part).to(device),
                        torch.from_numpy(area).to(device),
                        D_loss,
                    )
                    for pr_rows, ex_rows, part, area in groups
                ]
            ).mean()
            loss = loss + config.consistency_weight * l_c
            terms["l_c"] = l_c.item()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        elapsed += time.perf_counter() - t0
        window_steps += 1
        for k, v in {"loss": loss.item(), **terms}.items():
            window.setdefault(k, []).append(v)
        if step % config.checkpoint_every == 0 or step == config.steps:
            checkpoint()
        if step % config.log_every == 0 or step == config.steps:
            now = time.perf_counter()
            record = {"step": step, "lr": lr, **{k: float(np.mean(v)) for k, v in window.items()}}
            record["steps_per_s"] = window_steps / max(now - window_start, 1e-9)
            emit(record)
            window, window_start, window_steps = {}, now, 0

    metrics = {}
    init_model.to(device)
    for name in PREDICTORS:
        metrics[name] = {
            "finetuned": evaluate_samples(models[name], test_pairs, name, sidecar, D, material_category, device),
            "init": evaluate_samples(init_model, test_pairs, name, sidecar, D, material_category, device),
        }
    emit({"event": "done", "step": step, "train_s": elapsed, "metrics": metrics})
    init_summary = init_ckpt.get("summary") or {}
    summary = {
        "steps": step,
        "train_s": round(elapsed, 3),
        "use_consistency": config.use_consistency,
        "train_pairs": len(train_pairs),
        "test_pairs": len(test_pairs),
        "test_metrics": metrics,
        "finetune_config": config.to_dict(),
        "init": str(Path(init).resolve()),
        "pairs_dirs": [str(d.resolve()) for d in data_dirs],
        "seed": config.seed,
    }
    for name in PREDICTORS:
        own = {
            **summary,
            "predictor": name,
            "setting_loss": "fine-tuned on translated pairs: L_cat + L_mat + L_dis"
            + (" + L_c" if config.use_consistency else ""),
            "test_metrics": metrics[name]["finetuned"],
            "init_test_metrics": metrics[name]["init"],
            # export's parity inputs: the init's material build (a pairs dir is no MaterialDataset).
            "data_dir": init_summary.get("data_dir"),
            "train_samples": int(sum(len(s.ex_material if name == "exemplar" else s.pr_material) for s in train_pairs)),
            "test_samples": (metrics[name]["finetuned"] or {}).get("samples", 0),
        }
        save_checkpoint(
            out_dir / name / "model.pt",
            {
                "format": CHECKPOINT_FORMAT,
                "train_config": init_ckpt["train_config"],
                "model_config": init_ckpt["model_config"],
                "model": models[name].state_dict(),
                "summary": own,
                "materials": init_ckpt["materials"],
                "normalisation": {"mean": list(NORM_MEAN), "std": list(NORM_STD)},
                "library_spec_sha256": init_ckpt.get("library_spec_sha256"),
                "finetune_config": config.to_dict(),
            },
        )
    write_json(out_dir / "metrics.json", summary)
    return summary
