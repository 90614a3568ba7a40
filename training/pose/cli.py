"""``tmt train pose`` and ``tmt export pose``: parsers added by ``add_train_parser`` / ``add_export_parser``.

Each sets ``args.func(args) -> int``.
"""

from __future__ import annotations

import argparse

from tmt.cli_args import print_record
from training.cli_builder import export_parser, preset_config, print_summary, train_parser


def _train(args: argparse.Namespace) -> int:
    from training.pose.train import TrainConfig, train

    config = preset_config(TrainConfig, args, ("threads",))
    summary = train(
        config, args.data, args.out, steps=args.steps, batch_size=args.batch_size, seed=args.seed, log=print_record
    )
    print_summary({k: v for k, v in summary.items() if k != "config"})
    return 0


def _export(args: argparse.Namespace) -> int:
    from training.pose.export import export

    sidecar = export(args.checkpoint, args.out, data_dirs=args.data)
    print_summary(sidecar, ("onnx", "input", "outputs", "parity", "golden", "metrics", "latency"))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = train_parser(
        train_subparsers, "pose", "the camera pose network (resumes from OUT/checkpoints/last.pt)",
        data_help="`tmt data build` directories (or directories holding several)", several_data=True,
        options=("preset", "steps", "batch-size", "seed", "threads"),
    )
    p.set_defaults(func=_train)
    return p


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = export_parser(export_subparsers, "pose", "the camera pose network", out_default="models/pose.onnx")
    p.add_argument(
        "--data", nargs="+", default=None, metavar="DIR",
        help="data for the parity check and golden files (default: the training data)",
    )
    p.set_defaults(func=_export)
    return p
