"""``tmt transfer``: the main job in one process (no queue, no server)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tmt.labels import CATEGORIES
from tmt.shapes.up_axis import UP_AXES


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def save_previews(previews: dict, directory: Path) -> list[Path]:
    from PIL import Image

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, image in previews.items():
        path = directory / f"{name}.png"
        Image.fromarray(image).save(path)
        paths.append(path)
    return paths


def run_transfer(
    photo: Path,
    shape: Path,
    out: Path,
    *,
    report: Path | None = None,
    previews: Path | None = None,
    category: str | None = None,
    seed: int = 0,
    models: Path | None = None,
    up_axis: str = "auto",
    match_colour: bool = True,
) -> int:
    """Run one transfer and write its files; bad input raises InputError (exit 2 in the CLI)."""
    from services.pipeline import TransferOptions, TransferPipeline

    def progress(stage: str, fraction: float) -> None:
        print(f"[{fraction * 100:5.1f}%] {stage} done", file=sys.stderr, flush=True)

    pipeline = TransferPipeline(models_dir=models)
    try:
        options = TransferOptions(
            category=category, up_axis=up_axis, seed=seed, previews=previews is not None, match_colour=match_colour
        )
        result = pipeline.run(photo, shape, options, photo_name=str(photo), shape_name=str(shape), progress=progress)
    finally:
        pipeline.close()
    _write_bytes(out, result.glb)
    print(f"wrote {out} ({len(result.glb) / 1e6:.1f} MB)")
    if report:
        _write_bytes(report, json.dumps(result.report, indent=2).encode())
        print(f"wrote {report}")
    if previews is not None:
        for path in save_previews(result.previews, previews):
            print(f"wrote {path}")
    for part in result.report["parts"]:
        print(f"  {part['name']:28s} {part['material_name']:32s} {part['confidence']:.2f} ({part['source']})")
    return 0


def _transfer(args: argparse.Namespace) -> int:
    return run_transfer(
        args.photo, args.shape, args.out, report=args.report, previews=args.previews,
        category=args.category, seed=args.seed, models=args.models, up_axis=args.up_axis,
        match_colour=not args.library_colours,
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("transfer", help="transfer a photo's materials onto a segmented GLB")
    p.add_argument("--photo", type=Path, required=True, help="JPEG, PNG or WebP, with or without alpha")
    p.add_argument("--shape", type=Path, required=True, help="segmented GLB (one node per part, see README)")
    p.add_argument("--out", type=Path, required=True, help="output GLB")
    p.add_argument("--report", type=Path, default=None, help="report JSON")
    p.add_argument("--previews", type=Path, default=None, help="directory for preview PNGs")
    p.add_argument("--category", choices=CATEGORIES, default=None, help="default: inferred from the labels")
    p.add_argument(
        "--up-axis", choices=UP_AXES, default="auto",
        help="the shape's up axis (default: glTF's +y unless the part names show +z)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--library-colours", action="store_true",
        help="keep each library material's own colour (default: tinted to the photo's colour)",
    )
    p.add_argument("--models", type=Path, default=None, help="model directory (default: models/)")
    p.set_defaults(func=_transfer)
