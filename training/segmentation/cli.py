"""``tmt train segmentation`` and ``tmt export segmentation`` (the PhotoShape+ baseline's network)."""

from __future__ import annotations

import argparse
import sys

from training.cli_builder import export_parser, preset_config, print_summary, train_parser


def _train(args: argparse.Namespace) -> int:
    from training.segmentation.train import TrainConfig, train

    config = preset_config(TrainConfig, args, ("steps", "threads"))
    print_summary(train(config, args.data, args.out, log=lambda r: print(r, file=sys.stderr, flush=True)))
    return 0


def _export(args: argparse.Namespace) -> int:
    from training.segmentation.export import export

    print_summary(export(args.checkpoint, args.out, args.data), ("onnx", "parity", "metrics"))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    p = train_parser(
        train_subparsers, "segmentation", "the PhotoShape+ baseline's photo segmentation network",
        data_help="one category's `tmt data build` directory",
    )
    p.set_defaults(func=_train)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    p = export_parser(
        export_subparsers, "segmentation", "the PhotoShape+ baseline's segmentation network",
        out_help="e.g. models/segmentation_chair.onnx",
    )
    p.add_argument("--data", default=None, help="data for the parity check (default: the training data)")
    p.set_defaults(func=_export)
