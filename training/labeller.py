"""The part labeller (issue 14): PartNet labels and the category of a shape's parts from their geometry.

``python -m training.labeller --shapes 2400 --out runs/labeller --export models/part_labeller.onnx``

Trained on the generator's shapes, which carry true labels. Real files rarely split a chair as
PartNet does: a Wayfair or Poly Haven asset has one mesh per material (all the fabric, all the wood),
so most training shapes are first merged the same way (parts of one material group, of one label, or
two groups together) and a merged part is labelled by its largest member. One MLP reads each part's
numbers with the shape's (``tmt.shapes.labelling.features``) and has a label head per category; a
second reads the shape's numbers with the mean and maximum of its parts' and gives the category.
Both are one ONNX graph; the service runs it with onnxruntime (``tmt.shapes.labelling.labeller``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from torch import nn
from torch.nn import functional as F

from tmt.data.assign import material_group
from tmt.labels import CATEGORIES
from tmt.shapes import generate_shape
from tmt.shapes.labelling.features import PART_FEATURES, SHAPE_FEATURES, shape_and_part_features
from tmt.shapes.labelling.labeller import INPUT_NAME, OUTPUT_NAMES
from training.common import (
    OPSET,
    check_onnx,
    export_onnx,
    golden_paths,
    parity,
    seed_everything,
    sidecar_path,
    write_json,
)

FEATURES = PART_FEATURES + SHAPE_FEATURES
# How a training shape's parts are grouped before its features are taken (weights sum to 1).
MERGES = (("none", 0.3), ("label", 0.2), ("material_group", 0.35), ("two_groups", 0.15))
# Per-axis scale ranges (x = width, y = height, z = depth): a chair stretched wide is a sofa or a bench,
# a slipper chair is low and wide, a coffee table low, a console long and narrow.
STRETCH = {
    "chair": ((0.9, 3.2), (0.7, 1.15), (0.85, 1.6)),
    "table": ((0.6, 2.2), (0.55, 1.25), (0.6, 1.5)),
    "bed": ((0.75, 1.3), (0.8, 1.3), (0.85, 1.15)),
}
YAW_SHARE = 0.05


def merged_parts(shape, mode: str, rng: np.random.Generator) -> list[tuple[trimesh.Trimesh, str]]:
    """(mesh, label) per part after merging ``shape``'s parts by ``mode``; a merge takes its largest member's label."""
    if mode == "none":
        return [(p.mesh, p.label) for p in shape.parts]
    if mode == "label":
        keys = [p.label for p in shape.parts]
    else:
        keys = [material_group(shape.category, p.label) for p in shape.parts]
        if mode == "two_groups" and len(set(keys)) > 2:
            a, b = rng.choice(sorted(set(keys)), 2, replace=False)
            keys = [a if k == b else k for k in keys]
    out = []
    for key in dict.fromkeys(keys):
        members = [p for p, k in zip(shape.parts, keys) if k == key]
        largest = max(members, key=lambda p: p.mesh.area)
        mesh = members[0].mesh if len(members) == 1 else trimesh.util.concatenate([p.mesh for p in members])
        out.append((mesh, largest.label))
    return out


def _stretch(category: str, rng: np.random.Generator) -> np.ndarray:
    """A (3,) scale: real furniture is wider, lower or longer than the generator makes it."""
    if rng.random() < 0.4:
        return np.full(3, rng.uniform(0.85, 1.2))
    lo, hi = np.array(STRETCH[category]).T
    return np.exp(rng.uniform(np.log(lo), np.log(hi)))


def _yawed(meshes: list[trimesh.Trimesh], quarter_turns: int) -> list[trimesh.Trimesh]:
    if quarter_turns == 0:
        return meshes
    rot = trimesh.transformations.rotation_matrix(quarter_turns * np.pi / 2, (0, 1, 0))
    return [m.copy().apply_transform(rot) for m in meshes]


def build_set(shapes_per_category: int, seed: int) -> dict:
    """Features, label indices and category of every part of ``shapes_per_category`` shapes per category."""
    rng = np.random.default_rng(seed)
    names, weights = zip(*MERGES)
    rows, shape_ids, labels, cats, modes = [], [], [], [], []
    classes: dict[str, dict[str, int]] = {c: {} for c in CATEGORIES}
    sid = 0
    for ci, category in enumerate(CATEGORIES):
        for k in range(shapes_per_category):
            shape = generate_shape(category, seed * 100_003 + ci * 10_007 + k)
            mode = str(rng.choice(names, p=weights))
            parts = merged_parts(shape, mode, rng)
            meshes = [m for m, _ in parts]
            if rng.random() < YAW_SHARE:  # a few files face another way than glTF's +Z
                meshes = _yawed(meshes, int(rng.integers(1, 4)))
            meshes = [m.copy().apply_scale(_stretch(category, rng)) for m in meshes]
            shape_f, part_f = shape_and_part_features(meshes)
            rows.append(np.concatenate([part_f, np.repeat(shape_f[None], len(part_f), 0)], axis=1))
            for _, label in parts:
                labels.append(classes[category].setdefault(label, len(classes[category])))
            shape_ids += [sid] * len(parts)
            cats.append(ci)
            modes.append(mode)
            sid += 1
    return {
        "x": np.concatenate(rows).astype(np.float32),
        "shape": np.asarray(shape_ids),
        "label": np.asarray(labels),
        "category": np.asarray(cats),
        "mode": np.asarray(modes),
        "classes": {c: list(v) for c, v in classes.items()},
    }


def cached_set(out: Path, shapes_per_category: int, seed: int) -> dict:
    """``build_set``, kept in the run folder: the features take minutes, a training run seconds."""
    path = out / f"parts_{shapes_per_category}_{seed}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files if k != "classes"}
            data["classes"] = json.loads(str(z["classes"]))
        return data
    data = build_set(shapes_per_category, seed)
    np.savez(path, **{k: v for k, v in data.items() if k != "classes"}, classes=json.dumps(data["classes"]))
    return data


class Labeller(nn.Module):
    """Rows of one shape (parts, FEATURES) -> per-category label logits and the shape's category logits."""

    def __init__(self, n_classes: dict[str, int], mean: np.ndarray, std: np.ndarray, width: int = 192) -> None:
        super().__init__()
        self.register_buffer("mean", torch.from_numpy(mean.astype(np.float32)))
        self.register_buffer("std", torch.from_numpy(std.astype(np.float32)))
        self.parts = nn.Sequential(
            nn.Linear(FEATURES, width), nn.ReLU(), nn.Dropout(0.1), nn.Linear(width, width), nn.ReLU()
        )
        self.label_heads = nn.ModuleList(nn.Linear(width, n_classes[c]) for c in CATEGORIES)
        self.category = nn.Sequential(nn.Linear(SHAPE_FEATURES + 2 * PART_FEATURES, 64), nn.ReLU(), nn.Linear(64, 3))

    def forward(self, rows: torch.Tensor):
        """The exported graph: the rows of one shape (``batched`` with one shape, in ops ONNX has)."""
        x = (rows - self.mean) / self.std
        h = self.parts(x)
        part_x = x[:, :PART_FEATURES]
        pooled = torch.cat([x[:1, PART_FEATURES:], part_x.mean(0, keepdim=True), part_x.max(0, keepdim=True).values], 1)
        category = self.category(pooled).expand(rows.shape[0], 3)
        return (category, *(head(h) for head in self.label_heads))

    def batched(self, rows: torch.Tensor, shape_index: torch.Tensor, n_shapes: int):
        """Rows of many shapes at once (training): category logits per shape (n_shapes, 3), label logits per row."""
        x = (rows - self.mean) / self.std
        h = self.parts(x)
        part_x = x[:, :PART_FEATURES]
        index = shape_index[:, None].expand(-1, PART_FEATURES)
        counts = torch.zeros(n_shapes).index_add_(0, shape_index, torch.ones(len(rows)))
        mean = torch.zeros(n_shapes, PART_FEATURES).index_add_(0, shape_index, part_x) / counts[:, None]
        peak = torch.full((n_shapes, PART_FEATURES), -1e4).scatter_reduce(0, index, part_x, "amax")
        first = torch.zeros(n_shapes, SHAPE_FEATURES).index_copy_(0, shape_index, x[:, PART_FEATURES:])
        category = self.category(torch.cat([first, mean, peak], 1))
        return (category, *(head(h) for head in self.label_heads))


def _shape_batches(n_shapes: int, rng: np.random.Generator, per_batch: int):
    """Batches of whole shapes (the category head pools over one shape's rows)."""
    order = rng.permutation(n_shapes)
    for start in range(0, n_shapes, per_batch):
        yield order[start : start + per_batch]


def _rows_by_shape(data: dict) -> list[np.ndarray]:
    bounds = np.flatnonzero(np.diff(data["shape"])) + 1
    return np.split(np.arange(len(data["shape"])), bounds)


def _loss(model: Labeller, data: dict, rows: list[np.ndarray], batch: np.ndarray) -> torch.Tensor:
    idx = np.concatenate([rows[s] for s in batch])
    shape_index = torch.from_numpy(np.repeat(np.arange(len(batch)), [len(rows[s]) for s in batch]))
    out = model.batched(torch.from_numpy(data["x"][idx]), shape_index, len(batch))
    cats = torch.from_numpy(data["category"][batch])
    loss = 0.5 * F.cross_entropy(out[0], cats)
    target = torch.from_numpy(data["label"][idx])
    row_cat = cats[shape_index]
    for ci in range(len(CATEGORIES)):
        sel = row_cat == ci
        if sel.any():
            loss = loss + F.cross_entropy(out[1 + ci][sel], target[sel]) * sel.float().mean()
    return loss


def evaluate(model: Labeller, data: dict) -> dict:
    """Part label accuracy per category and merge mode, and shape category accuracy."""
    model.eval()
    rows = _rows_by_shape(data)
    hits: dict[str, list[int]] = {}
    cat_hits = []
    with torch.no_grad():
        for s, idx in enumerate(rows):
            out = model(torch.from_numpy(data["x"][idx]))
            ci = int(data["category"][s])
            pred = out[1 + ci].argmax(1).numpy()
            right = (pred == data["label"][idx]).tolist()
            for key in (CATEGORIES[ci], f"{CATEGORIES[ci]}/{data['mode'][s]}", "all"):
                hits.setdefault(key, []).extend(right)
            cat_hits.append(int(out[0][0].argmax()) == ci)
    model.train()
    return {
        "label_acc": {k: round(float(np.mean(v)), 4) for k, v in sorted(hits.items())},
        "category_acc": round(float(np.mean(cat_hits)), 4),
        "parts": len(data["label"]),
        "shapes": len(rows),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", type=int, default=2400, help="training shapes per category")
    parser.add_argument("--val-shapes", type=int, default=300, help="held-out shapes per category")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=Path("runs/labeller"))
    parser.add_argument("--export", type=Path, default=None, help="write the ONNX model and its sidecar here")
    args = parser.parse_args(argv)
    seed_everything(args.seed)
    torch.set_num_threads(2)
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.time()
    train = cached_set(args.out, args.shapes, args.seed)
    val = cached_set(args.out, args.val_shapes, args.seed + 1)  # other seeds: other shapes
    # Held-out labels the training set never had cannot be predicted; map them to -1 (always wrong).
    for c in CATEGORIES:
        known = {lab: i for i, lab in enumerate(train["classes"][c])}
        remap = np.array([known.get(lab, -1) for lab in val["classes"][c]])
        sel = val["category"][val["shape"]] == CATEGORIES.index(c)
        val["label"][sel] = remap[val["label"][sel]]
    data_s = time.time() - t0
    print(f"data: {len(train['label'])} training parts, {len(val['label'])} held-out, {data_s:.0f} s", flush=True)

    mean, std = train["x"].mean(0), train["x"].std(0) + 1e-3
    model = Labeller({c: len(train["classes"][c]) for c in CATEGORIES}, mean, std)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.epochs)
    rng = np.random.default_rng(args.seed)
    rows = _rows_by_shape(train)
    steps = 0
    for epoch in range(args.epochs):
        for batch in _shape_batches(len(rows), rng, 32):
            loss = _loss(model, train, rows, batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
            steps += 1
        sched.step()
        if epoch % 5 == 4 or epoch == args.epochs - 1:
            metrics = evaluate(model, val)
            print(json.dumps({"epoch": epoch + 1, "loss": round(float(loss.detach()), 4), **metrics}), flush=True)
    train_s = time.time() - t0 - data_s
    metrics = {"val": evaluate(model, val), "train_parts": len(train["label"]), "steps": steps,
               "wall_s": {"data": round(data_s), "train": round(train_s)}}
    torch.save({"state": model.state_dict(), "classes": train["classes"], "mean": mean, "std": std},
               args.out / "labeller.pt")
    write_json(args.out / "metrics.json", metrics)
    if args.export:
        export(model, train["classes"], metrics, args, val["x"][: len(_rows_by_shape(val)[0])])
    return 0


def export(model: Labeller, classes: dict, metrics: dict, args, example: np.ndarray) -> None:
    path = export_onnx(model, torch.from_numpy(example), args.export, input_name=INPUT_NAME, output_names=OUTPUT_NAMES)
    check_onnx(path)
    report = parity(model, path, example, input_name=INPUT_NAME, output_names=OUTPUT_NAMES)
    golden_in, golden_out = golden_paths(path)
    with torch.no_grad():
        golden = [o.numpy() for o in model(torch.from_numpy(example))]
    np.save(golden_in, example)
    np.savez(golden_out, **dict(zip(OUTPUT_NAMES, golden)))
    sidecar = {
        "format": 1,
        "model": "part_labeller",
        "onnx": path.name,
        "opset": OPSET,
        "input_size": FEATURES,
        "input": {"name": INPUT_NAME, "shape": ["parts", PART_FEATURES + SHAPE_FEATURES],
                  "features": "tmt.shapes.labelling.features.shape_and_part_features: a part's row, then the shape's"},
        "outputs": list(OUTPUT_NAMES),
        "categories": list(CATEGORIES),
        "classes": classes,
        "metrics": metrics,
        "parity": report,
        "golden": {"input": golden_in.name, "output": golden_out.name, "what": "the rows of one held-out shape",
                   "expected_category": int(golden[0][0].argmax())},
        "training": {"command": f"python -m training.labeller --shapes {args.shapes} --epochs {args.epochs} "
                                f"--seed {args.seed} --out {args.out} --export {args.export}",
                     "steps": metrics["steps"], "train_s": metrics["wall_s"]["train"],
                     "data_s": metrics["wall_s"]["data"], "shapes_per_category": args.shapes,
                     "merges": dict(MERGES), "stretch": STRETCH, "yaw_share": YAW_SHARE},
    }
    write_json(sidecar_path(path), sidecar)


if __name__ == "__main__":
    raise SystemExit(main())
