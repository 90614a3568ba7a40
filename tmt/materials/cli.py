"""``tmt materials ...``: regenerate the spec, build the map cache, compute distances, inspect."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["register"]


def _bar(stage: str, fraction: float) -> None:
    # A one-line progress bar on stderr, so stdout keeps only the figures.
    width = 30
    done = int(fraction * width)
    sys.stderr.write(f"\r{stage:<18} [{'#' * done}{'.' * (width - done)}] {fraction:6.1%}")
    if fraction >= 1.0:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _spec(args: argparse.Namespace) -> int:
    from tmt.materials.spec import SPEC_PATH, make_spec, spec_sha256, write_spec

    path = write_spec(make_spec(args.seed), SPEC_PATH, seed=args.seed)
    print(f"wrote {path} (seed {args.seed}, sha256 {spec_sha256(path)[:12]})")
    return 0


def _build(args: argparse.Namespace) -> int:
    from tmt.materials.library import load_library

    lib = load_library(args.cache, args.size)
    stats = lib.build(progress=_bar)
    print(
        f"built {stats['synthesised']} materials ({stats['cached']} already cached) at {stats['map_size']}px "
        f"in {stats['seconds']:.1f} s -> {stats['cache_dir']}"
    )
    return 0


def _print_table(table: dict) -> None:
    from tmt.materials.spec import CATEGORIES

    cats = CATEGORIES
    print("mean L2-Lab distance per category pair:")
    print(f"{'':>9}" + "".join(f"{c:>9}" for c in cats))
    for a in cats:
        row = [table["pairs"]["/".join(sorted((a, b)))] for b in cats]
        print(f"{a:>9}" + "".join(f"{x:9.2f}" for x in row))
    print(
        f"mean within {table['mean_within']:.2f}  mean across {table['mean_across']:.2f}  "
        f"mean off-diagonal {table['mean_offdiagonal']:.2f}  (within, per-category mean "
        f"{table['mean_within_categories']:.2f})"
    )


def _distances(args: argparse.Namespace) -> int:
    from tmt.materials.library import DISTANCES_PATH, load_library
    from tmt.materials.perceptual import compute_distances, distance_table

    lib = load_library(args.cache, args.size)
    t0 = time.perf_counter()
    D, timing = compute_distances(lib.specs, lib.maps, progress=_bar)
    DISTANCES_PATH.parent.mkdir(parents=True, exist_ok=True)
    # float32 compressed keeps the committed file well under 2 MB.
    np.savez_compressed(DISTANCES_PATH, D=D.astype(np.float32), spec_sha256=np.array(lib.spec_sha))
    _print_table(distance_table(D, lib.specs))
    print(
        f"rendered {len(lib.specs)} materials in {timing['render_seconds']:.1f} s (incl. map loading), "
        f"distances over {timing['pixels']} px in {timing['distance_seconds']:.1f} s, "
        f"total {time.perf_counter() - t0:.1f} s -> {DISTANCES_PATH}"
    )
    return 0


def _info(args: argparse.Namespace) -> int:
    from tmt.materials.library import load_library
    from tmt.materials.perceptual import distance_table
    from tmt.materials.spec import CATEGORIES

    lib = load_library(args.cache, args.size)
    tiles = np.array([s.tile_size_m for s in lib.specs])
    info = {
        "materials": len(lib.specs),
        "spec_sha256": lib.spec_sha,
        "map_size": lib.map_size,
        "categories": {
            c: {
                "count": len(lib.by_category(c)),
                "families": sorted({s.family for s in lib.by_category(c)}),
                "tile_size_m": [
                    min(s.tile_size_m for s in lib.by_category(c)),
                    max(s.tile_size_m for s in lib.by_category(c)),
                ],
            }
            for c in CATEGORIES
        },
        "tile_size_m": [float(tiles.min()), float(tiles.max())],
    }
    try:
        info["distances"] = distance_table(lib.distances(), lib.specs)
    except (FileNotFoundError, RuntimeError) as err:
        info["distances"] = None
        info["distances_error"] = str(err)
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"{info['materials']} materials, spec {lib.spec_sha[:12]}, maps {lib.map_size}px")
    for c, d in info["categories"].items():
        print(
            f"  {c:<8} {d['count']:>4}  tile {d['tile_size_m'][0]:.3f}-{d['tile_size_m'][1]:.3f} m  "
            f"families: {', '.join(d['families'])}"
        )
    if info["distances"]:
        _print_table(info["distances"])
    else:
        print(f"distances: {info['distances_error']}")
    return 0


def _preview(args: argparse.Namespace) -> int:
    from PIL import Image

    from tmt.materials.library import load_library
    from tmt.materials.perceptual import render_library
    from tmt.materials.spec import CATEGORIES

    lib = load_library(args.cache, args.size)
    if args.ids:
        ids = args.ids
    else:  # a few of each category, spread over the ids
        ids = [
            s.id for c in CATEGORIES for s in lib.by_category(c)[:: max(1, len(lib.by_category(c)) // 8)][:8]
        ]
    specs = [lib.specs[i] for i in ids]
    images, _ = render_library(specs, lib.maps)
    cell = images.shape[1]
    tiles = []
    for spec, render in zip(specs, images):  # a column per material: render, swatch, normal
        m = lib.maps(spec.id)
        sw = [np.asarray(Image.fromarray(a).resize((cell, cell))) for a in (m.base_color, m.normal)]
        tiles.append(np.concatenate([render, *sw], 0))
    cols = 8
    while len(tiles) % cols:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.concatenate(tiles[r : r + cols], 1) for r in range(0, len(tiles), cols)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "materials_preview.png"
    Image.fromarray(np.concatenate(rows, 0)).save(path)
    (out / "materials_preview.txt").write_text("\n".join(s.name for s in specs) + "\n")
    print(f"wrote {path} ({len(specs)} materials: render, base colour, normal per column)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``materials`` and its subcommands to the top-level parser."""
    from tmt.materials.spec import DEFAULT_SEED

    parser = subparsers.add_parser("materials", help="the procedural PBR material library")
    sub = parser.add_subparsers(dest="materials_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--cache", default=None, help="map cache root (default $TMT_CACHE_DIR or ~/.cache/tmt)"
        )
        p.add_argument("--size", type=int, default=256, help="map side in pixels")

    p = sub.add_parser("spec", help="regenerate data/spec.json from the seed")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.set_defaults(func=_spec)
    p = sub.add_parser("build", help="synthesise all maps into the cache")
    common(p)
    p.set_defaults(func=_build)
    p = sub.add_parser("distances", help="render the standard scene for all, write data/distances.npz")
    common(p)
    p.set_defaults(func=_distances)
    p = sub.add_parser("info", help="counts, tile sizes, distance table")
    common(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_info)
    p = sub.add_parser("preview", help="write a contact sheet PNG")
    common(p)
    p.add_argument("--out", required=True)
    p.add_argument("--ids", type=int, nargs="*")
    p.set_defaults(func=_preview)
