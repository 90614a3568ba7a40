"""``tmt train NETWORK`` and ``tmt export NETWORK``: each network's package adds its own subcommand."""

from __future__ import annotations

import argparse
import importlib
import logging

NETWORKS = ("material", "pose", "translation", "segmentation", "photo_segmentation")


def register(subparsers: argparse._SubParsersAction) -> None:
    logging.getLogger("training").setLevel(logging.WARNING)
    train = subparsers.add_parser("train", help="train the networks (needs the train extra: torch, onnx)")
    train_sub = train.add_subparsers(dest="train_command", metavar="NETWORK", required=True)
    export = subparsers.add_parser(
        "export", help="export trained networks to ONNX with sidecar and golden files"
    )
    export_sub = export.add_subparsers(dest="export_command", metavar="NETWORK", required=True)
    for name in NETWORKS:
        module = importlib.import_module(f"training.{name}.cli")
        module.add_train_parser(train_sub)
        module.add_export_parser(export_sub)
