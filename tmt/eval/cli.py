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


def _eval(args: argparse.Namespace) -> int:
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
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
    config = BenchmarkConfig(pairs_per_group=per_group, seed=args.seed)
    data_dir = Path(args.data or REPO / "data" / f"benchmark-{per_group}-{args.seed}")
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
        )
        meta = {
            "command": command,
            "date": datetime.date.today().isoformat(),
            "pairs": len(records),
            "pairs_per_group": per_group,
            "seed": args.seed,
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
        "--data", default=None, help="benchmark directory (built or resumed; default data/benchmark-N-SEED)"
    )
    p.add_argument(
        "--docs", default=None, help="where results.md, results.json and results/ go (default docs/)"
    )
    p.add_argument("--models", default=str(REPO / "models"))
    p.add_argument(
        "--runs", default=str(REPO / "runs"), help="training runs holding the ablation checkpoints"
    )
    p.set_defaults(func=_eval)
