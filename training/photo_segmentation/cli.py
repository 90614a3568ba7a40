"""``tmt train photo-segmentation`` and ``tmt export photo-segmentation`` (the pipeline's part segmentation of the photo)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from tmt.cli_args import positive_int
from training.cli_builder import export_parser, print_summary, train_parser


def _train(args: argparse.Namespace) -> int:
    from training.photo_segmentation.train import TrainConfig, train

    overrides = {k: v for k, v in {"steps": args.steps, "train_limit": args.limit}.items() if v is not None}
    config = replace(TrainConfig(), **overrides)
    if args.copies is not None:
        config = replace(config, maps=replace(config.maps, copies=args.copies))
    print_summary(train(config, args.data, args.out, args.backbone, log=lambda r: print(r, file=sys.stderr, flush=True)))
    return 0


def _export(args: argparse.Namespace) -> int:
    from training.photo_segmentation.export import export

    print_summary(export(args.checkpoint, args.out), ("onnx", "parity", "metrics"))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    p = train_parser(
        train_subparsers, "photo-segmentation", "the photo's part segmentation on the material backbone's maps",
        data_help="one category's `tmt data build` directory", options=("steps",),
        out_help="run directory (keeps its maps; resumes from OUT/checkpoints/last.pt)",
    )
    p.add_argument("--backbone", default="models/material_backbone.onnx")
    p.add_argument("--copies", type=positive_int, default=None, help="degraded copies of each training view")
    p.add_argument("--limit", type=positive_int, default=None, help="shapes per split (smoke runs)")
    p.set_defaults(func=_train)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    p = export_parser(
        export_subparsers, "photo-segmentation", "the photo's part segmentation decoder",
        out_help="e.g. models/photo_segmentation_chair.onnx",
    )
    p.set_defaults(func=_export)
