"""``tmt train segmentation`` and ``tmt export segmentation`` (the PhotoShape+ baseline's network)."""

from __future__ import annotations

import argparse
import json
import sys

from tmt.cli_args import positive_int


def _train(args: argparse.Namespace) -> int:
    from training.segmentation.train import TrainConfig, train

    overrides = {k: v for k, v in {"steps": args.steps, "threads": args.threads}.items() if v is not None}
    config = TrainConfig.preset(args.preset, **overrides)
    summary = train(config, args.data, args.out, log=lambda r: print(r, file=sys.stderr, flush=True))
    print(json.dumps(summary, indent=2))
    return 0


def _export(args: argparse.Namespace) -> int:
    from training.segmentation.export import export

    sidecar = export(args.checkpoint, args.out, args.data)
    print(json.dumps({k: sidecar[k] for k in ("onnx", "parity", "metrics")}, indent=2))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    p = train_subparsers.add_parser(
        "segmentation", help="the PhotoShape+ baseline's photo segmentation network"
    )
    p.add_argument("--data", required=True, help="one category's `tmt data build` directory")
    p.add_argument("--out", required=True, help="run directory (resumes from OUT/checkpoints/last.pt)")
    p.add_argument("--preset", choices=("cpu", "gpu", "smoke"), default="cpu")
    p.add_argument("--steps", type=positive_int, default=None)
    p.add_argument("--threads", type=positive_int, default=None)
    p.set_defaults(func=_train)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    p = export_subparsers.add_parser("segmentation", help="the PhotoShape+ baseline's segmentation network")
    p.add_argument("--checkpoint", required=True, help="a model.pt written by `tmt train segmentation`")
    p.add_argument("--out", required=True, help="e.g. models/segmentation_chair.onnx")
    p.add_argument("--data", default=None, help="data for the parity check (default: the training data)")
    p.set_defaults(func=_export)
