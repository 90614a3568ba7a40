"""``tmt shapes``: generate procedural shapes as GLB files, list the families."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from tmt.labels import CATEGORIES


def shape_seed(seed: int, k: int) -> int:
    """The seed of the ``k``-th shape of a run seeded with ``seed`` (independent streams per k)."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("shapes", help="procedural part-segmented shapes")
    sub = parser.add_subparsers(dest="shapes_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])

    gen = sub.add_parser("generate", help="write N shapes as GLB files plus summary.json")
    gen.add_argument("--category", required=True, choices=CATEGORIES)
    gen.add_argument("--count", type=int, default=10, help="number of shapes (default 10)")
    gen.add_argument(
        "--seed", type=int, default=0, help="run seed; shape k uses a seed derived from (seed, k)"
    )
    gen.add_argument("--out", type=Path, required=True, help="output folder")
    gen.add_argument("--family", default=None, help="one family for all shapes (default: drawn per shape)")
    gen.set_defaults(func=_generate)

    fam = sub.add_parser("families", help="list the structural families per category")
    fam.set_defaults(func=_families)

    info = sub.add_parser("info", help="read a segmented GLB as the service would and list its parts")
    info.add_argument("file", type=Path)
    info.add_argument("--category", choices=CATEGORIES, default=None)
    info.add_argument("--max-faces", type=int, default=500_000)
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(func=_info)


def _info(args: argparse.Namespace) -> int:
    """Bad files raise InputError, which the top-level CLI turns into a message and exit 2."""
    from tmt.shapes import read_glb

    shape = read_glb(args.file, category=args.category, max_faces=args.max_faces)
    parts = [{"name": p.name, "label": p.label, "faces": len(p.mesh.faces)} for p in shape.parts]
    summary = {"file": str(args.file), "category": shape.category, "faces": shape.face_count(), "parts": parts}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{args.file}: {shape.category}, {len(parts)} parts, {shape.face_count()} faces")
        for p in parts:
            print(f"  {p['name']:28s} {p['label']}  ({p['faces']} faces)")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from tmt.shapes import family_error, generate_shape, write_glb

    if error := family_error(args.category, args.family):
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.count < 0:
        print("error: --count must be >= 0", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    records, families, labels = [], Counter(), Counter()
    start = time.perf_counter()
    for k in range(args.count):
        seed = shape_seed(args.seed, k)
        shape = generate_shape(args.category, seed, args.family)
        name = f"{args.category}_{args.seed}_{k}.glb"
        write_glb(shape, args.out / name)
        part_labels = [p.label for p in shape.parts]
        families[shape.family] += 1
        labels.update(part_labels)
        records.append(
            {
                "file": name,
                "seed": seed,
                "family": shape.family,
                "parts": len(shape.parts),
                "labels": sorted(set(part_labels)),
                "faces": shape.face_count(),
            }
        )
        print(
            f"[{k + 1}/{args.count}] {name}: {shape.family}, {len(shape.parts)} parts, "
            f"{shape.face_count()} faces"
        )
    seconds = time.perf_counter() - start
    summary = {
        "category": args.category,
        "seed": args.seed,
        "count": args.count,
        "shapes": records,
        "totals": {
            "families": dict(sorted(families.items())),
            "labels": dict(sorted(labels.items())),
            "faces": sum(r["faces"] for r in records),
            "seconds": round(seconds, 3),
            "shapes_per_second": round(args.count / seconds, 2) if seconds > 0 else None,
        },
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    rate = summary["totals"]["shapes_per_second"]
    print(f"wrote {args.count} shapes and summary.json to {args.out} ({rate} shapes/s)")
    return 0


def _families(args: argparse.Namespace) -> int:
    from tmt.shapes import FAMILIES

    for category, names in FAMILIES.items():
        print(f"{category}: {', '.join(names)}")
    return 0
