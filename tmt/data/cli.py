"""``tmt data``: build the synthetic training and test renders."""

from __future__ import annotations

import argparse
import json
import sys

from tmt.cli_args import positive_int as _positive
from tmt.labels import CATEGORIES


def _build(args: argparse.Namespace) -> int:
    from tmt.data.build import BuildConfig, build_dataset, print_progress
    from tmt.shapes import family_error

    if error := family_error(args.category, args.family):
        print(f"error: --family: {error}", file=sys.stderr)
        return 2
    config = BuildConfig(
        args.category, args.shapes, args.views, args.seed, args.size, args.test_every, args.family
    )
    summary = build_dataset(config, args.out, progress=print_progress)
    print(json.dumps(summary, indent=2))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser("data", help="build synthetic training data (renders, labels, depth, cameras)")
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND", required=True)
    build = sub.add_parser("build", help="render generated shapes with grouped materials from sampled cameras")
    build.add_argument("--category", choices=CATEGORIES, required=True)
    build.add_argument("--shapes", type=_positive, required=True, help="number of shapes")
    build.add_argument("--views", type=_positive, default=5, help="views per shape")
    build.add_argument("--seed", type=int, default=0)
    build.add_argument("--size", type=_positive, default=256, help="render size in pixels")
    build.add_argument("--test-every", type=_positive, default=10, help="every n-th shape is held out for testing")
    build.add_argument("--family", default=None, help="one structural family for every shape (default: drawn per shape)")
    build.add_argument("--out", required=True, help="output directory (re-running resumes it)")
    build.set_defaults(func=_build)
    register_pairs(sub)
    register_benchmark(sub)


def _pairs(args: argparse.Namespace) -> int:
    from tmt.data.pairs import PairsConfig, build_pairs, print_progress

    config = PairsConfig(args.category, args.pairs, args.seed, args.size, args.render_scale, args.test_every)
    summary = build_pairs(config, args.out, progress=print_progress)
    print(json.dumps(summary, indent=2))
    return 0


def register_pairs(sub: argparse._SubParsersAction) -> None:
    pairs = sub.add_parser(
        "pairs", help="image-translation pairs: exemplar photo of one shape, semantic projection of another"
    )
    pairs.add_argument("--category", choices=CATEGORIES, required=True)
    pairs.add_argument("--pairs", type=_positive, required=True, help="number of pairs")
    pairs.add_argument("--seed", type=int, default=0)
    pairs.add_argument("--size", type=_positive, default=128, help="crop size in pixels")
    pairs.add_argument("--render-scale", type=_positive, default=2, help="render at size x this, then crop")
    pairs.add_argument("--test-every", type=_positive, default=10, help="every n-th pair is a test pair")
    pairs.add_argument("--out", required=True, help="output directory (re-running resumes it)")
    pairs.set_defaults(func=_pairs)


def _benchmark(args: argparse.Namespace) -> int:
    from tmt.eval.benchmark import BenchmarkConfig, build_benchmark

    config = BenchmarkConfig(pairs_per_group=args.pairs_per_group, seed=args.seed)
    records = build_benchmark(config, args.out, log=lambda m: print(m, file=sys.stderr, flush=True))
    groups = sorted({r["group"] for r in records})
    print(json.dumps({"out": args.out, "pairs": len(records), "groups": groups}, indent=2))
    return 0


def register_benchmark(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser(
        "benchmark", help="the held-out evaluation benchmark (tmt eval builds it too): pairs in three groups"
    )
    bench.add_argument("--pairs-per-group", type=_positive, default=24, help="pairs per category and group")
    bench.add_argument("--seed", type=int, default=20261212)
    bench.add_argument("--out", required=True, help="output directory (re-running resumes it)")
    bench.set_defaults(func=_benchmark)
