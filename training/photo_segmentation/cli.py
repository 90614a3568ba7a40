"""``tmt train photo-segmentation`` and ``tmt export photo-segmentation`` (the pipeline's part segmentation of the photo)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

from tmt.cli_args import positive_int


def _train(args: argparse.Namespace) -> int:
    from training.photo_segmentation.train import TrainConfig, train

    config = TrainConfig()
    overrides = {k: v for k, v in {"steps": args.steps, "train_limit": args.limit}.items() if v is not None}
    config = replace(config, **overrides)
    if args.copies is not None:
        config = replace(config, maps=replace(config.maps, copies=args.copies))
    summary = train(config, args.data, args.out, args.backbone, log=lambda r: print(r, file=sys.stderr, flush=True))
    print(json.dumps(summary, indent=2))
    return 0


def _export(args: argparse.Namespace) -> int:
    from training.photo_segmentation.export import export

    sidecar = export(args.checkpoint, args.out)
    print(json.dumps({k: sidecar[k] for k in ("onnx", "parity", "metrics")}, indent=2))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    p = train_subparsers.add_parser(
        "photo-segmentation", help="the photo's part segmentation on the material backbone's maps"
    )
    p.add_argument("--data", required=True, help="one category's `tmt data build` directory")
    p.add_argument("--out", required=True, help="run directory (keeps its maps; resumes from OUT/checkpoints/last.pt)")
    p.add_argument("--backbone", default="models/material_backbone.onnx")
    p.add_argument("--steps", type=positive_int, default=None)
    p.add_argument("--copies", type=positive_int, default=None, help="degraded copies of each training view")
    p.add_argument("--limit", type=positive_int, default=None, help="shapes per split (smoke runs)")
    p.set_defaults(func=_train)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    p = export_subparsers.add_parser("photo-segmentation", help="the photo's part segmentation decoder")
    p.add_argument("--checkpoint", required=True, help="a model.pt written by `tmt train photo-segmentation`")
    p.add_argument("--out", required=True, help="e.g. models/photo_segmentation_chair.onnx")
    p.set_defaults(func=_export)
