"""``tmt eval``: build the held-out benchmark, run every method on it, write the results page."""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

from tmt.cli_args import positive_int

REPO = Path(__file__).resolve().parents[2]
QUICK_PAIRS = 2
REAL_SHAPES = 2  # shapes per real photo
PHOTO_SIZE = 512  # the exemplar photos' side: the material head reads texture at a 512 px frame (docs/ablations.md)


def _eval(args: argparse.Namespace) -> int:
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if args.real:
        return _eval_real(args)
    from services.models import load_model
    from tmt.eval.benchmark import BenchmarkConfig, build_benchmark
    from tmt.eval.metrics import mean_offdiagonal
    from tmt.eval.report import write_all
    from tmt.eval.run import Evaluator, evaluate_all
    from tmt.eval.variants import export_variants

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    started = time.perf_counter()
    per_group = args.pairs_per_group or (QUICK_PAIRS if args.quick else 24)
    config = BenchmarkConfig(pairs_per_group=per_group, seed=args.seed, size=args.photo_size)
    sized = "" if args.photo_size == 256 else f"-{args.photo_size}px"
    data_dir = Path(args.data or REPO / "data" / f"benchmark-{per_group}-{args.seed}{sized}")
    docs_dir = Path(args.docs or (REPO / "out" / "eval-quick" if args.quick else REPO / "docs"))
    records = build_benchmark(config, data_dir, log=log)
    log(f"benchmark: {len(records)} pairs in {data_dir} ({time.perf_counter() - started:.0f} s)")
    variants, missing = export_variants(Path(args.runs), REPO / "out" / "eval" / "variants", log=log)
    for stem, why in missing.items():
        log(f"not available: {stem} ({why})")
    evaluator = Evaluator(args.models, variants)
    try:
        results = evaluate_all(evaluator, data_dir, records, robustness_every=3, log=log)
        models = dict(evaluator.pipeline.model_hashes)
        for stem, model in evaluator._models.items():
            if model is not None:
                models[stem] = model.sha256
        feature_model = load_model("material", args.models)
        command = (
            "tmt eval"
            + (" --quick" if args.quick else "")
            + (f" --pairs-per-group {args.pairs_per_group}" if args.pairs_per_group else "")
            + (f" --photo-size {args.photo_size}" if args.photo_size != PHOTO_SIZE else "")
        )
        meta = {
            "command": command,
            "date": datetime.date.today().isoformat(),
            "pairs": len(records),
            "pairs_per_group": per_group,
            "seed": args.seed,
            "photo_size": args.photo_size,
            "models": models,
            "missing": missing,
            "quick": args.quick,
        }
        meta["wall_s"] = round(time.perf_counter() - started, 1)
        figures = write_all(results, meta, mean_offdiagonal(evaluator.D), feature_model, docs_dir)
    finally:
        evaluator.close()
    all_rows = figures["table3"]["all"]
    for method, row in all_rows.items():
        print(
            f"{method:16s} Mat-acc {row['mat_acc']}% Cat-acc {row['cat_acc']}% Mat-dis {row['mat_dis']} L2-Lab {row['image_l2_lab']}"
        )
    print(
        f"wrote {docs_dir / 'results.md'} and {docs_dir / 'results.json'} in {time.perf_counter() - started:.0f} s"
    )
    return 0


def _eval_real(args: argparse.Namespace) -> int:
    """``tmt eval --real``: the real-photo development set; only its part of the results is rewritten."""
    from tmt.eval.manifest import DEFAULT_MANIFEST, load_manifest
    from tmt.eval.real import HELD_OUT, SHAPE_POOL, RealEvaluator
    from tmt.eval.real_report import GALLERY, GALLERY_LIKE, gallery, save_real, summarise_real
    from tmt.eval.report import git_state

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    started = time.perf_counter()
    manifest_path = Path(args.manifest or DEFAULT_MANIFEST)
    manifest = load_manifest(manifest_path)  # refuses a missing or malformed manifest before any model loads
    docs_dir = Path(args.docs or REPO / "docs")
    log(f"real photos: {len(manifest.images)} images of {manifest.entries} entries in {manifest_path}")
    evaluator = RealEvaluator(args.models, args.shapes_per_photo)
    try:
        transfers = evaluator.evaluate(manifest, log=log)
        log("the same images on shapes like the photographed objects (the entries' 'like' families)")
        like_transfers = evaluator.evaluate(manifest, log=log, like=True)
        models = evaluator.pipeline.model_hashes
    finally:
        evaluator.close()
    command = (
        "tmt eval --real"
        + (f" --manifest {args.manifest}" if args.manifest else "")
        + (f" --shapes-per-photo {args.shapes_per_photo}" if args.shapes_per_photo != REAL_SHAPES else "")
    )
    manifest_name = manifest_path.resolve()
    meta = {
        "command": command,
        "date": datetime.date.today().isoformat(),
        "manifest": str(
            manifest_name.relative_to(REPO) if manifest_name.is_relative_to(REPO) else manifest_name
        ),
        "entries": manifest.entries,
        "images": len(manifest.images),
        "skipped": manifest.skipped,
        "shapes_per_photo": args.shapes_per_photo,
        "seed_pool": [HELD_OUT, HELD_OUT + SHAPE_POOL - 1],
        "models": models,
        "wall_s": round(time.perf_counter() - started, 1),
        **git_state(),
    }
    real = summarise_real([t.record for t in transfers], meta)
    real["like"] = summarise_real([t.record for t in like_transfers], meta)
    gallery(transfers, docs_dir / "results" / GALLERY, args.shapes_per_photo)
    gallery(like_transfers, docs_dir / "results" / GALLERY_LIKE, args.shapes_per_photo)
    save_real(docs_dir, real)
    overall = real["overall"]
    right = "-" if overall["right_pct"] is None else f"{overall['right_pct']}%"
    colour = "-" if overall["ciede2000_mean"] is None else overall["ciede2000_mean"]
    print(
        f"real photos: {len(manifest.images)} images x {args.shapes_per_photo} shapes, {overall['groups']} part groups: "
        f"{right} right; mean CIEDE2000 {colour} ({overall['colour_groups']} groups in view; library colours "
        f"{overall['ciede2000_library_mean']}); "
        f"{len(real['refused'])} images refused by the pipeline"
    )
    for name, row in real["by_category"].items():
        print(f"  {name:6s} {row['right']}/{row['groups']} right, CIEDE2000 {row['ciede2000_mean']}")
    like = real["like"]["overall"]
    print(
        f"on shapes like the objects: {like['groups']} part groups, {like['right_pct']}% right; "
        f"mean CIEDE2000 {like['ciede2000_mean']} (library colours {like['ciede2000_library_mean']})"
    )
    print(
        f"wrote {docs_dir / 'results.json'} (real) and the Real photos section of {docs_dir / 'results.md'}"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval", help="the paper's evaluation on a held-out benchmark -> docs/results.md"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_PAIRS} pairs per category and group (CI smoke), written to out/eval-quick/",
    )
    p.add_argument(
        "--pairs-per-group", type=positive_int, default=None, help="pairs per category and group (default 24)"
    )
    p.add_argument("--seed", type=int, default=20261212)
    p.add_argument(
        "--photo-size",
        type=positive_int,
        default=PHOTO_SIZE,
        help=f"the exemplar photos' side in pixels (default {PHOTO_SIZE}: texture a camera would see)",
    )
    p.add_argument(
        "--data", default=None, help="benchmark directory (built or resumed; default data/benchmark-N-SEED[-Spx])"
    )
    p.add_argument(
        "--docs", default=None, help="where results.md, results.json and results/ go (default docs/)"
    )
    p.add_argument("--models", default=str(REPO / "models"))
    p.add_argument(
        "--runs", default=str(REPO / "runs"), help="training runs holding the ablation checkpoints"
    )
    p.add_argument(
        "--real",
        action="store_true",
        help="the real-photo development set instead: results.json['real'] and results.md's Real photos section",
    )
    p.add_argument(
        "--manifest",
        default=None,
        help="with --real: the photos' manifest (default tests/data/real/manifest.json)",
    )
    p.add_argument(
        "--shapes-per-photo",
        type=positive_int,
        default=REAL_SHAPES,
        help=f"with --real: generated shapes each photo is transferred onto (default {REAL_SHAPES})",
    )
    p.set_defaults(func=_eval)
