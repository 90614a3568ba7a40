"""The arguments every ``tmt train NETWORK`` and ``tmt export NETWORK`` command shares, declared once.

A network's ``cli.py`` asks for a train parser (``train_parser``: ``--data``, ``--out`` and the options its
config takes) and an export parser (``export_parser``: ``--checkpoint``, ``--out``), adds what is its own,
builds its config with ``preset_config`` and prints its summary with ``print_summary``. torch is imported
only when a command runs, so ``tmt --help`` works without the training extra.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable

from tmt.cli_args import positive_int

PRESETS = ("cpu", "gpu", "smoke")
RUN_DIR_HELP = "run directory: train.log, checkpoints/ (resumed from), model.pt, metrics.json"


def train_parser(
    subparsers: argparse._SubParsersAction,
    name: str,
    help: str,
    *,
    data_help: str,
    several_data: bool = False,
    options: Iterable[str] = ("preset", "steps", "threads"),
    out_help: str = RUN_DIR_HELP,
) -> argparse.ArgumentParser:
    """``tmt train NAME`` with ``--data`` (one directory, or several), ``--out`` and each of ``options``:
    ``preset``, ``steps``, ``batch-size``, ``seed``, ``threads``."""
    p = subparsers.add_parser(name, help=help)
    if several_data:
        p.add_argument("--data", required=True, nargs="+", metavar="DIR", help=data_help)
    else:
        p.add_argument("--data", required=True, help=data_help)
    p.add_argument("--out", required=True, help=out_help)
    options = set(options)
    unknown = options - {"preset", "steps", "batch-size", "seed", "threads"}
    if unknown:
        raise ValueError(f"unknown train options {sorted(unknown)}")
    if "preset" in options:
        p.add_argument("--preset", choices=PRESETS, default="cpu")
    if "steps" in options:
        p.add_argument("--steps", type=positive_int, default=None)
    if "batch-size" in options:
        p.add_argument("--batch-size", type=positive_int, default=None)
    if "seed" in options:
        p.add_argument("--seed", type=int, default=None)
    if "threads" in options:
        p.add_argument("--threads", type=positive_int, default=None, help="torch threads (default: the preset's)")
    return p


def export_parser(
    subparsers: argparse._SubParsersAction,
    name: str,
    help: str,
    *,
    out_default: str | None = None,
    out_required: bool = True,
    out_help: str | None = None,
) -> argparse.ArgumentParser:
    """``tmt export NAME`` with ``--checkpoint`` (a ``tmt train NAME`` run's model.pt) and ``--out``: required, or
    ``out_default`` when given, or left None for the command to name (``out_required=False``)."""
    p = subparsers.add_parser(name, help=help)
    p.add_argument("--checkpoint", required=True, help=f"a model.pt written by `tmt train {name}`")
    required = out_required and out_default is None
    default_help = f"default: {out_default}" if out_default else f"e.g. models/{name.replace('-', '_')}.onnx"
    p.add_argument("--out", required=required, default=out_default, help=out_help or default_help)
    return p


def preset_config(config_class, args: argparse.Namespace, fields: Iterable[str] = ("threads", "batch_size")):
    """``config_class.preset(args.preset)`` with each of ``fields`` the command line gives on top."""
    overrides = {f: getattr(args, f) for f in fields if getattr(args, f, None) is not None}
    return config_class.preset(args.preset, **overrides)


def print_summary(summary: dict, keys: Iterable[str] | None = None) -> None:
    """The summary (or its ``keys`` that it has) as JSON on stdout: what a script reads."""
    chosen = summary if keys is None else {k: summary[k] for k in keys if k in summary}
    print(json.dumps(chosen, indent=2))
