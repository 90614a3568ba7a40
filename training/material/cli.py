"""``tmt train material`` and ``tmt export material``.

torch is imported only when a command runs, so ``tmt --help`` works without the training extra.
"""

from __future__ import annotations

import argparse
import json
import sys

from tmt.cli_args import positive_int as _positive


def _train_material(args: argparse.Namespace) -> int:
    from training.material.train import TrainConfig, train

    overrides = {}
    if args.threads is not None:
        overrides["threads"] = args.threads
    config = TrainConfig.preset(args.preset, **overrides)

    def show(record: dict) -> None:
        print(
            " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items()),
            file=sys.stderr,
            flush=True,
        )

    summary = train(
        config,
        args.data,
        args.out,
        setting=args.setting,
        steps=args.steps,
        batch_size=args.batch_size,
        seed=args.seed,
        log=show,
    )
    print(json.dumps(summary, indent=2))
    return 0


def _finetune_material(args: argparse.Namespace) -> int:
    from training.material.finetune import finetune

    def show(record: dict) -> None:
        print(
            " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items()),
            file=sys.stderr,
            flush=True,
        )

    summary = finetune(
        args.data,
        args.out,
        init=args.init,
        models_dir=args.models,
        steps=args.steps,
        batch_size=args.batch_size,
        seed=args.seed,
        use_consistency=not args.no_consistency,
        threads=args.threads,
        log=show,
    )
    print(json.dumps(summary, indent=2))
    return 0


def _export_material(args: argparse.Namespace) -> int:
    from training.material.export import export

    sidecar = export(args.checkpoint, args.out, data_dir=args.data, measure_latency=args.latency)
    brief = {k: sidecar[k] for k in ("onnx", "input", "outputs", "parity", "golden", "metrics")}
    if "latency" in sidecar:
        brief["latency"] = sidecar["latency"]
    print(json.dumps(brief, indent=2))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    material = train_subparsers.add_parser(
        "material", help="the material prediction network (resumes from OUT/checkpoints/last.pt)"
    )
    material.add_argument("--data", required=True, nargs="+", help="`tmt data build` directories (one per category)")
    material.add_argument(
        "--out", required=True, help="run directory: train.log, checkpoints/, model.pt, metrics.json"
    )
    material.add_argument(
        "--setting",
        type=int,
        choices=(1, 2, 3),
        default=None,
        help="1: L_cat+L_mat; 2: +L_dis; 3: metric learning, then 2 (default 3)",
    )
    material.add_argument(
        "--steps", type=_positive, default=None, help="optimisation steps, all stages together"
    )
    material.add_argument("--batch-size", type=_positive, default=None)
    material.add_argument("--seed", type=int, default=None)
    material.add_argument(
        "--threads", type=_positive, default=None, help="torch threads (cpu/smoke preset: 1)"
    )
    material.add_argument("--preset", choices=("smoke", "cpu", "gpu"), default="cpu")
    material.set_defaults(func=_train_material)

    ft = train_subparsers.add_parser(
        "material-finetune",
        help="fine-tune the exemplar and projection material predictors on translated pairs (paper 4.3)",
    )
    ft.add_argument("--data", required=True, nargs="+", help="`tmt data pairs` directories (one per category)")
    ft.add_argument(
        "--out", required=True, help="run directory: exemplar/model.pt, projection/model.pt, cache/, train.log"
    )
    ft.add_argument("--init", default="runs/material/model.pt", help="the pre-trained material checkpoint")
    ft.add_argument("--models", default="models", help="directory with translation_<category>.onnx")
    ft.add_argument("--steps", type=_positive, default=None)
    ft.add_argument("--batch-size", type=_positive, default=None, help="pairs per step")
    ft.add_argument("--seed", type=int, default=0)
    ft.add_argument("--no-consistency", action="store_true", help="leave out L_c (Table 2 ablation)")
    ft.add_argument("--threads", type=_positive, default=1, help="torch threads")
    ft.set_defaults(func=_finetune_material)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    mat = export_subparsers.add_parser("material", help="the material prediction network")
    mat.add_argument("--checkpoint", required=True, help="a model.pt written by `tmt train material`")
    mat.add_argument("--out", default="models/material.onnx")
    mat.add_argument(
        "--data", default=None, help="data for the parity check (default: the training data dir)"
    )
    mat.add_argument("--latency", action="store_true", help="also time torch vs onnxruntime (1 thread)")
    mat.set_defaults(func=_export_material)
