"""Train the object-mask head on composites (``python -m training.object_mask``).

1. Draw composites (``composites.make_composite``) and run the frozen material backbone on each,
   letterboxed as the service does; the four maps (float16) and the target (the object's alpha
   area-averaged to the 56 x 56 grid) are cached in chunks under ``--out``, so a rerun resumes.
2. Train ``MaskDecoder`` with binary cross-entropy plus soft Dice; report IoU on held-out
   composites (other shapes: the data's test split) at the grid and, through the service's own
   GrabCut refinement, at full size.
3. Export the head to ONNX with its sidecar and golden files.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from services.models import load_model
from services.object_mask import letterbox, separate_learned, unletterbox
from tmt.materials.library import load_library
from tmt.vision.regions import backbone_input
from training.common import (
    OPSET,
    check_onnx,
    golden_paths,
    onnx_session,
    seed_everything,
    sidecar_path,
    write_json,
)
from training.object_mask.composites import MIXES, Textures, load_cutout, make_composite, render_paths
from training.object_mask.model import INPUT_NAMES, OUTPUT_NAMES, MaskDecoder

GRID = 56
CHUNK = 250


def _target(alpha: np.ndarray, box) -> np.ndarray:
    """The object's alpha in the letterboxed square, area-averaged to the GRID."""
    x0, y0, sw, sh = box
    square = np.zeros((224, 224), np.float32)
    square[y0 : y0 + sh, x0 : x0 + sw] = cv2.resize(alpha, (sw, sh), interpolation=cv2.INTER_AREA)
    return cv2.resize(square, (GRID, GRID), interpolation=cv2.INTER_AREA)


def build_chunk(path: Path, seed: int, count: int, paths, textures, backbone, keep_images: bool, mix: str) -> None:
    rng = np.random.default_rng(seed)
    cut = lambda r: load_cutout(*paths[int(r.integers(len(paths)))])
    maps = {n: [] for n in INPUT_NAMES}
    targets, images, alphas = [], [], []
    for _ in range(count):
        rgb, alpha, _ = make_composite(rng, cut, textures, MIXES[mix])
        square, box = letterbox(rgb)
        out = backbone.run(image=backbone_input(square))
        for n in INPUT_NAMES:
            maps[n].append(out[n][0].astype(np.float16))
        targets.append(_target(alpha, box))
        if keep_images:
            images.append(rgb)
            alphas.append(alpha)
    extra = {}
    if keep_images:  # composites have several sizes: keep them as an object array
        extra = {"images": np.array(images, dtype=object), "alphas": np.array(alphas, dtype=object)}
    np.savez(path, target=np.stack(targets).astype(np.float16), **{n: np.stack(v) for n, v in maps.items()}, **extra)


def cached_split(out: Path, split: str, count: int, seed: int, data_root: str, state: dict, mix: str) -> dict:
    """All chunks of a split (built where missing), concatenated."""
    chunks = []
    for k in range(0, count, CHUNK):
        path = out / "cache" / f"{split}_{seed}_{k // CHUNK:04d}.npz"
        if not path.is_file():
            if "backbone" not in state:
                state["backbone"] = load_model("material_backbone")
                state["textures"] = Textures(load_library())
            if split not in state:
                state[split] = render_paths(data_root, "train" if split == "train" else "test")
            path.parent.mkdir(parents=True, exist_ok=True)
            t0 = time.time()
            build_chunk(path, seed * 100_003 + k, min(CHUNK, count - k), state[split], state["textures"],
                        state["backbone"], keep_images=split != "train", mix=mix)
            print(f"{split} chunk {k // CHUNK}: {time.time() - t0:.0f} s", flush=True)
        chunks.append(dict(np.load(path, allow_pickle=split != "train")))
    return {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}


def _loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits)
    dice = 1 - (2 * (p * target).sum((1, 2, 3)) + 1) / (p.sum((1, 2, 3)) + target.sum((1, 2, 3)) + 1)
    return bce + 0.5 * dice.mean()


def _inputs(data: dict, idx) -> list[torch.Tensor]:
    return [torch.from_numpy(data[n][idx].astype(np.float32)) for n in INPUT_NAMES]


def grid_iou(model: MaskDecoder, data: dict) -> float:
    model.eval()
    scores = []
    with torch.no_grad():
        for start in range(0, len(data["target"]), 64):
            idx = slice(start, start + 64)
            pred = torch.sigmoid(model(*_inputs(data, idx))).numpy()[:, 0] > 0.5
            true = data["target"][idx].astype(np.float32) > 0.5
            inter, union = (pred & true).sum((1, 2)), (pred | true).sum((1, 2))
            scores.extend((inter / np.maximum(union, 1)).tolist())
    model.train()
    return float(np.mean(scores))


def full_size_iou(model: MaskDecoder, data: dict, limit: int = 200) -> dict:
    """IoU at the composite's own size: the grid's probability alone, and refined by GrabCut."""
    from services.segment import separate_background

    model.eval()
    rough, refined, classic = [], [], []
    with torch.no_grad():
        for i in range(min(limit, len(data["target"]))):
            rgb, alpha = data["images"][i], data["alphas"][i] > 0.5
            prob = torch.sigmoid(model(*_inputs(data, slice(i, i + 1)))).numpy()[0, 0]
            _, box = letterbox(rgb)
            full = unletterbox(prob, box, *rgb.shape[:2])
            for scores, mask in ((rough, full > 0.5), (refined, separate_learned(rgb, full)), (classic, separate_background(rgb))):
                scores.append(float((mask & alpha).sum() / max((mask | alpha).sum(), 1)))
    model.train()
    return {"probability_over_half": round(float(np.mean(rough)), 4), "grabcut_refined": round(float(np.mean(refined)), 4),
            "colour_separation": round(float(np.mean(classic)), 4), "pictures": len(rough)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=12000, help="training composites")
    parser.add_argument("--val", type=int, default=500, help="held-out composites (test-split shapes)")
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--data", default="data")
    parser.add_argument("--mix", choices=sorted(MIXES), default="rooms", help="how often the harder cases are drawn")
    parser.add_argument("--out", type=Path, default=Path("runs/object_mask"))
    parser.add_argument("--export", type=Path, default=None, help="write the ONNX head and its sidecar here")
    parser.add_argument("--from-checkpoint", action="store_true",
                        help="measure and export the run's last checkpoint (object_mask.pt) instead of training")
    args = parser.parse_args(argv)
    seed_everything(args.seed)
    torch.set_num_threads(2)
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.time()
    state: dict = {}
    val = cached_split(args.out, "val", args.val, args.seed + 1, args.data, state, args.mix)
    model = MaskDecoder()
    if args.from_checkpoint:
        checkpoint = torch.load(args.out / "object_mask.pt")
        return _measure_and_export(model, checkpoint, val, args, checkpoint.get("data_s", 0.0))
    train = cached_split(args.out, "train", args.train, args.seed, args.data, state, args.mix)
    data_s = time.time() - t0
    print(f"data: {len(train['target'])} training composites, {len(val['target'])} held-out, {data_s:.0f} s", flush=True)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=1e-4)
    steps_per_epoch = len(train["target"]) // 32
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 2e-3, total_steps=args.epochs * steps_per_epoch)
    rng = np.random.default_rng(args.seed)
    steps = 0
    for epoch in range(args.epochs):
        order = rng.permutation(len(train["target"]))
        for b in range(steps_per_epoch):
            idx = np.sort(order[b * 32 : (b + 1) * 32])
            inputs = _inputs(train, idx)
            target = torch.from_numpy(train["target"][idx].astype(np.float32))[:, None]
            if rng.random() < 0.5:  # mirror: furniture has no handedness
                inputs, target = [x.flip(-1) for x in inputs], target.flip(-1)
            loss = _loss(model(*inputs), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            steps += 1
        print(json.dumps({"epoch": epoch + 1, "loss": round(float(loss.detach()), 4), "val_grid_iou": round(grid_iou(model, val), 4),
                          "s": round(time.time() - t0)}), flush=True)
        torch.save({"state": model.state_dict(), "epoch": epoch + 1, "steps": steps, "train_s": round(time.time() - t0 - data_s),
                    "data_s": round(data_s)},
                   args.out / "object_mask.pt")
    return _measure_and_export(model, torch.load(args.out / "object_mask.pt"), val, args, data_s)


def _measure_and_export(model: MaskDecoder, checkpoint: dict, val: dict, args, data_s: float) -> int:
    model.load_state_dict(checkpoint["state"])
    steps, train_s = checkpoint["steps"], checkpoint["train_s"]
    metrics = {"val_grid_iou": round(grid_iou(model, val), 4), "val_full_size_iou": full_size_iou(model, val),
               "train_composites": args.train, "val_composites": len(val["target"]), "steps": steps,
               "wall_s": {"data": round(data_s), "train": round(train_s)}}
    print(json.dumps(metrics), flush=True)
    write_json(args.out / "metrics.json", metrics)
    if args.export:
        export(model, val, metrics, args)
    return 0


def _parity(model: MaskDecoder, path: Path, example: list[np.ndarray], atol: float = 1e-4) -> dict:
    """torch and onnxruntime on the same four maps; raises beyond ``atol`` (absolute, on logits)."""
    with torch.no_grad():
        expected = model(*(torch.from_numpy(e) for e in example)).numpy()
    got = onnx_session(path).run(list(OUTPUT_NAMES), dict(zip(INPUT_NAMES, example)))[0]
    diff = float(np.abs(expected - got).max())
    if got.shape != expected.shape or diff > atol:
        raise AssertionError(f"onnxruntime and torch disagree on the object-mask logits: max abs diff {diff:.3g}")
    return {"atol": atol, "batch": len(example[0]), "outputs": {"logits": {"max_abs": diff}}}


def export(model: MaskDecoder, val: dict, metrics: dict, args) -> None:
    model.eval()
    example = [val[n][:2].astype(np.float32) for n in INPUT_NAMES]
    args.export.parent.mkdir(parents=True, exist_ok=True)
    dynamic = {**{n: {0: "batch"} for n in INPUT_NAMES}, **{n: {0: "batch"} for n in OUTPUT_NAMES}}
    with torch.no_grad():
        torch.onnx.export(model, tuple(torch.from_numpy(e) for e in example), str(args.export), input_names=list(INPUT_NAMES),
                          output_names=list(OUTPUT_NAMES), dynamic_axes=dynamic, opset_version=OPSET, dynamo=False)
    check_onnx(args.export)
    report = _parity(model, args.export, example)
    golden_in, golden_out = golden_paths(args.export, ".npz")
    with torch.no_grad():
        golden = model(*(torch.from_numpy(e[:1]) for e in example)).numpy()
    np.savez_compressed(golden_in, **{n: e[:1] for n, e in zip(INPUT_NAMES, example)})
    np.savez_compressed(golden_out, logits=golden)
    sidecar = {
        "format": 1,
        "model": "object_mask",
        "onnx": args.export.name,
        "opset": OPSET,
        "backbone": "material_backbone",
        "input_size": 224,
        "inputs": {n: ["batch", c, 224 // s, 224 // s] for n, c, s in zip(INPUT_NAMES, (24, 40, 112, 320), (4, 8, 16, 32))},
        "letterbox": "services.object_mask.letterbox: the photo scaled into the 224 square, centred on grey (127) bars",
        "outputs": {"logits": ["batch", 1, GRID, GRID]},
        "metrics": metrics,
        "parity": report,
        "golden": {"input": golden_in.name, "output": golden_out.name, "what": "the backbone maps of one held-out composite",
                   "object_share": round(float((golden > 0).mean()), 4)},
        "training": {"command": f"python -m training.object_mask --train {args.train} --val {args.val} --epochs {args.epochs} "
                                f"--seed {args.seed} --data {args.data} --mix {args.mix} --out {args.out} --export {args.export}",
                     "steps": metrics["steps"], "train_s": metrics["wall_s"]["train"], "data_s": metrics["wall_s"]["data"]},
    }
    write_json(sidecar_path(args.export), sidecar)
