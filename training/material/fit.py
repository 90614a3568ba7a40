"""``tmt train material``: descriptors, Settings 1-3, the colour rule, held-out metrics and the floors.

Steps, each kept in ``out_dir`` so a re-run resumes where it stopped:

1. ``material_backbone.onnx``: the pretrained backbone, exported once.
2. ``features_train.npz`` / ``features_test.npz``: region descriptors of each split (``features.py``).
3. ``setting{1,2,3}/model.pt``: the heads (``head.py``); the validation shapes (every 10th training
   shape) are left out of training.
4. The colour rule's beta and sigma (``services.material_rule``), chosen on the validation shapes.
5. ``metrics.json``: Cat-acc, Mat-acc and Mat-dis on the test split for each Setting with and
   without the colour rule, and the floors every network must beat: the nearest training region
   by its six Lab numbers, and the most common category (with its most common material).
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from services.material_rule import material_scores
from tmt.cli_args import record_text
from tmt.eval.metrics import mean_offdiagonal
from tmt.vision.regions import REGION_LAB
from training.common import write_json
from training.material.features import FeatureConfig, build_features
from training.material.head import (
    FeatureSet,
    HeadTrainConfig,
    MaterialHead,
    load_head,
    predict_logits,
    train_ensemble,
)
from training.material.photo_aug import SMALL_PHOTOS

BETAS = (0.25, 0.5, 1.0)
SIGMAS = (None, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0)


def drop_context(data: FeatureSet) -> FeatureSet:
    """The descriptors without their part-context columns (between the pooled features and the colour)."""
    keep = np.r_[0 : data.layout.pooled, data.x.shape[1] - 6 : data.x.shape[1]]
    return replace(data, x=data.x[:, keep])


def library_arrays():
    from tmt.materials import CATEGORIES, load_library

    library = load_library()
    return library.distances(), np.array([CATEGORIES.index(s.category) for s in library.specs])


def scores(predicted: np.ndarray, data: FeatureSet, D: np.ndarray, material_category: np.ndarray) -> dict:
    """Mat-acc, Cat-acc (the chosen material's category) and Mat-dis (raw D and over D's mean), in %."""
    dis = D[predicted, data.material]
    return {
        "mat_acc": round(100.0 * float((predicted == data.material).mean()), 2),
        "cat_acc": round(100.0 * float((material_category[predicted] == data.category).mean()), 2),
        "mat_dis": round(float(dis.mean()), 3),
        "mat_dis_normalised": round(float(dis.mean()) / mean_offdiagonal(D), 4),
        "regions": len(data),
    }


def material_colours(train: FeatureSet, n_materials: int, material_category: np.ndarray) -> np.ndarray:
    """(M, 3): each material's median Lab colour over its training regions (its category's median if it has none,
    all materials' median if the category has none)."""
    lab = train.x[:, REGION_LAB]
    out = np.zeros((n_materials, 3), np.float32)
    seen = np.zeros(n_materials, bool)
    for m in np.unique(train.material):
        out[m] = np.median(lab[train.material == m], axis=0)
        seen[m] = True
    for c in np.unique(material_category):
        missing = ~seen & (material_category == c)
        donors = seen & (material_category == c)
        if missing.any():
            out[missing] = np.median(out[donors if donors.any() else seen], axis=0)
    return out


def rule_probs(model: MaterialHead, data: FeatureSet, material_category, material_lab, beta, sigma) -> np.ndarray:
    cat, mat, _ = predict_logits(model, data.x)
    return material_scores(cat, mat, material_category, data.x[:, REGION_LAB], material_lab, beta=beta, sigma=sigma)


def tune_rule(model, val: FeatureSet, material_category, material_lab, D) -> dict:
    """The (beta, sigma) with the best validation Mat-acc, Cat-acc breaking ties; every grid point kept."""
    grid = []
    for beta in BETAS:
        for sigma in SIGMAS:
            predicted = rule_probs(model, val, material_category, material_lab, beta, sigma).argmax(1)
            grid.append({"beta": beta, "sigma": sigma, **scores(predicted, val, D, material_category)})
    best = max(grid, key=lambda g: (g["mat_acc"] + 0.5 * g["cat_acc"]))
    return {"beta": best["beta"], "sigma": best["sigma"], "validation": best, "grid": grid}


def colour_floor(train: FeatureSet, test: FeatureSet, chunk: int = 2048) -> np.ndarray:
    """Each test region takes the material of the training region nearest in its 6 Lab numbers."""
    a, b = train.x[:, -6:].astype(np.float32), test.x[:, -6:].astype(np.float32)
    a2 = (a**2).sum(1)
    out = np.empty(len(b), np.int64)
    for i in range(0, len(b), chunk):
        d = a2[None, :] - 2.0 * b[i : i + chunk] @ a.T
        out[i : i + chunk] = train.material[d.argmin(1)]
    return out


def majority_floor(train: FeatureSet, test: FeatureSet, material_category) -> np.ndarray:
    category = np.bincount(train.category).argmax()
    in_category = train.material[train.category == category]
    return np.full(len(test), np.bincount(in_category).argmax(), np.int64)


def fit_material(
    data_dirs: list[str | Path],
    out_dir: str | Path,
    *,
    settings: tuple[int, ...] = (1, 2, 3),
    steps: int = 6000,
    feature_config: FeatureConfig | None = None,
    workers: int = 2,
    seed: int = 0,
    head_seed: int | None = None,
    context_noise: float = 0.0,
    texture_dropout: float = 0.0,
    members: int = 1,
    log=print,
) -> dict:
    from training.material.backbone import export_backbone

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    feature_config = feature_config or FeatureConfig(seed=seed)
    backbone = out_dir / "material_backbone.onnx"
    if not backbone.exists():
        export_backbone(backbone, variant=feature_config.backbone)
    paths = {}
    # The test regions keep the default camera, so runs trained on other small-photo mixes score the same regions.
    test_config = replace(feature_config, copies=1, seed=seed + 1, small_photos=SMALL_PHOTOS, coloured_lights=0.0)
    for split, config in (("train", feature_config), ("test", test_config)):
        paths[split] = build_features(data_dirs, split, backbone, out_dir / f"features_{split}.npz", config, workers=workers, log=log)
    D, material_category = library_arrays()
    full_train, test = FeatureSet.load(paths["train"]), FeatureSet.load(paths["test"])
    train, val = full_train.split_by_shape()
    material_lab = material_colours(full_train, len(D), material_category)
    np.save(out_dir / "material_lab.npy", material_lab)  # before the heads: a Setting can be exported once trained
    per_material = np.bincount(full_train.material, minlength=len(D))
    metrics: dict = {
        "data_dirs": [str(d) for d in data_dirs],
        "frame": feature_config.frame,
        "backbone_size": feature_config.backbone_size,
        "small_photos": list(feature_config.small_photos),
        "coloured_lights": feature_config.coloured_lights,
        "detail": feature_config.detail,
        "regions": {"train": len(train), "validation": len(val), "test": len(test)},
        "regions_per_material": {
            "min": int(per_material.min()),
            "median": float(np.median(per_material)),
            "materials_with_100_or_more": int((per_material >= 100).sum()),
        },
        "floors": {
            "colour_nearest_neighbour": scores(colour_floor(full_train, test), test, D, material_category),
            "most_common_category": scores(majority_floor(full_train, test, material_category), test, D, material_category),
        },
        "settings": {},
    }
    def fit_setting(setting: int, run: Path, train: FeatureSet, val: FeatureSet, test: FeatureSet) -> dict:
        if (run / "model.pt").exists():
            model, _ = load_head(run / "model.pt")
        else:
            config = HeadTrainConfig(
                setting=setting, steps=steps, seed=seed if head_seed is None else head_seed, context_noise=context_noise,
                texture_dropout=texture_dropout,
            )
            emit = lambda r: log(record_text(r))
            model = train_ensemble(train, run, config, D, material_category, members=members, log=emit)
        rule = tune_rule(model, val, material_category, material_lab, D)
        plain = rule_probs(model, test, material_category, material_lab, 1.0, None).argmax(1)
        ruled = rule_probs(model, test, material_category, material_lab, rule["beta"], rule["sigma"]).argmax(1)
        write_json(run / "rule.json", rule)
        return {
            "without_colour_rule": scores(plain, test, D, material_category),
            "with_colour_rule": scores(ruled, test, D, material_category),
            "rule": {k: rule[k] for k in ("beta", "sigma", "validation")},
        }

    for setting in settings:
        metrics["settings"][str(setting)] = fit_setting(setting, out_dir / f"setting{setting}", train, val, test)
        log(f"setting {setting}: {json.dumps(metrics['settings'][str(setting)])}")
    if full_train.meta.get("config", {}).get("context") and 3 in settings:
        # What the part context buys: Setting 3 on the same descriptors with the context columns dropped.
        without = [drop_context(d) for d in (train, val, test)]
        metrics["ablations"] = {"setting3_without_part_context": fit_setting(3, out_dir / "setting3-no-context", *without)}
        log(f"setting 3 without the part context: {json.dumps(metrics['ablations'])}")
    metrics["seconds"] = round(time.perf_counter() - started, 1)
    write_json(out_dir / "metrics.json", metrics)
    return metrics
