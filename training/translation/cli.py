"""``tmt train translation`` and ``tmt export translation``."""

from __future__ import annotations

import argparse
import sys

from tmt.cli_args import print_record
from training.cli_builder import export_parser, preset_config, print_summary, train_parser


def _train_translation(args: argparse.Namespace) -> int:
    from training.translation.train import TrainConfig, train

    config = preset_config(TrainConfig, args)
    summary = train(config, args.data, args.out, steps=args.steps, seed=args.seed, log=print_record)
    if args.category and summary["category"] != args.category:
        print(f"warning: --category {args.category} but the data is {summary['category']}", file=sys.stderr)
    print_summary(summary, ("category", "steps", "steps_per_s", "feature_net", "metrics"))
    return 0


def _export_translation(args: argparse.Namespace) -> int:
    from training.common import load_checkpoint
    from training.translation.export import export

    out = args.out
    if out is None:
        category = (load_checkpoint(args.checkpoint).get("summary") or {}).get("category", "unknown")
        out = f"models/translation_{category}.onnx"
    sidecar = export(args.checkpoint, out, data_dir=args.data, latency=not args.no_latency)
    print_summary(
        {k: sidecar.get(k) for k in ("onnx", "category", "inputs", "outputs", "parity", "golden", "metrics", "latency")}
    )
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    tr = train_parser(
        train_subparsers, "translation",
        "the image translation network, one per category (resumes from OUT/checkpoints/last.pt)",
        data_help="a `tmt data pairs` directory", options=("preset", "steps", "batch-size", "seed", "threads"),
    )
    tr.add_argument(
        "--category", choices=("chair", "table", "bed"), default=None,
        help="checked against the data's category (the data decides)",
    )
    tr.set_defaults(func=_train_translation)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    ex = export_parser(
        export_subparsers, "translation", "the image translation network",
        out_required=False, out_help="default: models/translation_<category>.onnx",
    )
    ex.add_argument("--data", default=None, help="pairs for parity and golden files (default: the training data)")
    ex.add_argument("--no-latency", action="store_true", help="skip the torch vs onnxruntime timings")
    ex.set_defaults(func=_export_translation)
