"""``tmt train material`` and ``tmt export material``.

torch is imported only when a command runs, so ``tmt --help`` works without the training extra.
"""

from __future__ import annotations

import argparse
import json
import sys

from tmt.cli_args import positive_int as _positive
from tmt.vision.regions import BACKBONE_CHANNELS
from training.cli_builder import print_summary
from training.material.photo_aug import SMALL_PHOTOS


def _fit_material(args: argparse.Namespace) -> int:
    from training.material.features import FeatureConfig
    from training.material.fit import fit_material

    summary = fit_material(
        args.data,
        args.out,
        settings=tuple(args.settings),
        steps=args.steps,
        feature_config=FeatureConfig(
            copies=args.copies,
            seed=args.seed,
            keep_maps=args.keep_maps,
            frame=args.frame,
            backbone_size=args.backbone_size,
            small_photos=tuple(args.small_photos),
            coloured_lights=args.coloured_lights,
            misplaced=args.misplaced,
            detail=args.detail,
            backbone=args.backbone,
            spread=args.spread,
        ),
        workers=args.workers,
        seed=args.seed,
        head_seed=args.head_seed,
        context_noise=args.context_noise,
        texture_dropout=args.texture_dropout,
        members=args.members,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print_summary(summary, ("regions", "regions_per_material", "floors", "settings"))
    return 0


def _tune_material(args: argparse.Namespace) -> int:
    from training.material.finetune import FinetuneConfig, evaluate_finetuned, finetune
    from training.material.fit import library_arrays

    D, _ = library_arrays()
    log = lambda record: print(json.dumps(record), file=sys.stderr, flush=True)
    finetune(args.run, args.out, FinetuneConfig(steps=args.steps, seed=args.seed), D, log=log)
    print_summary(evaluate_finetuned(args.run, args.out, log=lambda *_: None))
    return 0


def _tune_on_pairs(args: argparse.Namespace) -> int:
    from pathlib import Path

    from training.material.translated_pairs import PairSetConfig, PairTuneConfig, finetune_on_pairs

    pair_set = PairSetConfig(pairs_per_group=args.pairs_per_group, seed=args.seed)
    data = Path(args.data or f"data/tune-pairs-{pair_set.pairs_per_group}-{pair_set.seed}")
    config = PairTuneConfig(steps=args.steps, consistency=args.consistency)
    log = lambda line: print(line if isinstance(line, str) else json.dumps(line), file=sys.stderr, flush=True)
    metrics = finetune_on_pairs(Path(args.run), Path(args.out), pair_set=pair_set, config=config, data_dir=data, log=log)
    print_summary(metrics["validation"])
    return 0


def _export_material_head(args: argparse.Namespace) -> int:
    from pathlib import Path

    from training.material.head_export import export_head

    run = Path(args.run)
    metrics_path = run / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    checkpoint = Path(args.checkpoint) if args.checkpoint else run / f"setting{args.setting}" / "model.pt"
    if args.checkpoint:
        tuned_metrics = checkpoint.parents[1] / "metrics.json"
        metrics = json.loads(tuned_metrics.read_text()) if tuned_metrics.exists() else {}
    sidecar = export_head(checkpoint, args.out, run_dir=run, metrics=metrics, copy_backbone=not args.checkpoint, floors=not args.checkpoint)
    print_summary(sidecar, ("onnx", "backbone", "input", "outputs", "parity", "golden", "colour_rule"))
    return 0


def add_train_parser(train_subparsers: argparse._SubParsersAction) -> None:
    fit = train_subparsers.add_parser(
        "material",
        help="the material network on the pretrained backbone: descriptors, Settings 1-3, colour rule, floors (resumes)",
    )
    fit.add_argument("--data", required=True, nargs="+", help="`tmt data build` directories (one per category)")
    fit.add_argument("--out", required=True, help="run directory: features, setting{1,2,3}/, metrics.json")
    fit.add_argument("--settings", type=int, nargs="+", choices=(1, 2, 3), default=[1, 2, 3])
    fit.add_argument("--steps", type=_positive, default=6000, help="optimisation steps per Setting")
    fit.add_argument("--copies", type=_positive, default=2, help="degraded copies of each training view")
    fit.add_argument("--workers", type=_positive, default=2, help="processes computing descriptors")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--head-seed", type=int, default=None, help="the heads' seed (default: --seed); the descriptors keep --seed's")
    fit.add_argument(
        "--context-noise",
        type=float,
        default=0.0,
        help="share of training regions whose part group is swapped for another the same place can have (head.SWAPPABLE)",
    )
    fit.add_argument(
        "--texture-dropout",
        type=float,
        default=0.0,
        help="share of training regions whose shallow maps' columns are set to the training mean (head.HeadTrainConfig)",
    )
    fit.add_argument(
        "--members", type=_positive, default=1, help="heads per Setting trained from successive seeds, averaged as one"
    )
    fit.add_argument("--keep-maps", action="store_true", help="keep each view's stride-16 map for `tmt train material-tune`")
    fit.add_argument("--frame", type=_positive, default=256, help="side of the framed cut-out the regions are read from")
    fit.add_argument(
        "--backbone-size", type=_positive, default=224, help="the backbone's input side (a multiple of 32; 224: the shared file)"
    )
    fit.add_argument(
        "--small-photos",
        type=float,
        nargs=2,
        metavar=("SHARE", "SCALE"),
        default=list(SMALL_PHOTOS),
        help="share of training views shrunk and upscaled like a small photo, and the smallest scale (up to 0.8)",
    )
    fit.add_argument(
        "--coloured-lights", type=float, default=0.0, help="share of training views lit by two coloured lights"
    )
    fit.add_argument(
        "--misplaced", type=float, default=0.0,
        help="share of whole-part regions also read shifted and widened into their surroundings (FeatureConfig.misplaced)",
    )
    fit.add_argument(
        "--detail",
        action="store_true",
        help="each descriptor also says how much its view was upscaled (tmt.vision.regions.photo_detail)",
    )
    fit.add_argument(
        "--backbone",
        choices=sorted(BACKBONE_CHANNELS),
        default="lite0",
        help="the ImageNet EfficientNet-Lite the descriptors are read with (lite0: the backbone every model shares)",
    )
    fit.add_argument(
        "--spread",
        action="store_true",
        help="each pooled map's spread under the region beside its mean (tmt.vision.regions.pool_under_masks)",
    )
    fit.set_defaults(func=_fit_material)
    tune = train_subparsers.add_parser(
        "material-tune",
        help="fine-tune the backbone's stride-32 stage with the Setting 3 head (a `tmt train material` run made with "
        "maps kept; resumes)",
    )
    tune.add_argument("--run", required=True, help="the `tmt train material --keep-maps` run directory")
    tune.add_argument("--out", required=True, help="where the tuned stage, head, rule and metrics go")
    tune.add_argument("--steps", type=_positive, default=1500)
    tune.add_argument("--seed", type=int, default=0)
    tune.set_defaults(func=_tune_material)
    pairs = train_subparsers.add_parser(
        "material-pairs",
        help="the exemplar and projection predictors fine-tuned on translated training pairs, with and without L_c "
        "(paper 4.3, Table 2; builds the pairs, resumes)",
    )
    pairs.add_argument("--run", default="runs/material", help="the `tmt train material` run (its Setting 3 head)")
    pairs.add_argument("--out", default="runs/material-pairs", help="{exemplar,projection}{,_nolc}/, metrics.json")
    pairs.add_argument("--data", default=None, help="training pairs directory (default data/tune-pairs-N-SEED)")
    pairs.add_argument("--pairs-per-group", type=_positive, default=40, help="pairs per category and group")
    pairs.add_argument("--seed", type=int, default=20261223)
    pairs.add_argument("--steps", type=_positive, default=1500)
    pairs.add_argument("--consistency", type=float, default=1.0, help="the weight of L_c in the L_c pair")
    pairs.set_defaults(func=_tune_on_pairs)


def add_export_parser(export_subparsers: argparse._SubParsersAction) -> None:
    head = export_subparsers.add_parser("material", help="the material head and the shared backbone, from `tmt train material`")
    head.add_argument("--run", default="runs/material", help="the `tmt train material` run directory")
    head.add_argument("--setting", type=int, choices=(1, 2, 3), default=3)
    head.add_argument(
        "--checkpoint", default=None, help="a fine-tuned head (`tmt train material-pairs`) instead of the run's Setting"
    )
    head.add_argument("--out", default="models/material.onnx")
    head.set_defaults(func=_export_material_head)
