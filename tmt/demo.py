"""``tmt demo``: the embedded default job.

By default it runs the transfer on the bundled sample (``samples/``: a generated chair GLB
and an exemplar photo of another chair) and writes the result GLB, report and previews.
``--world`` shows the synthetic world instead: a generated chair, table and bed with grouped
library materials, rendered from sampled photo-like views beside their semantic projections.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from tmt.labels import CATEGORIES


def run_world_demo(out: Path, views: int = 3, size: int = 384, seed: int = 7) -> list[Path]:
    from tmt.data.assign import assign_materials
    from tmt.data.build import unpremultiply
    from tmt.labels import vocabulary
    from tmt.materials import load_library
    from tmt.render.backgrounds import composite, sample_background
    from tmt.render.camera import sample_camera
    from tmt.render.lights import sample_rig
    from tmt.render.palette import colorize_labels
    from tmt.render.renderer import RenderPart, ShapeRenderer
    from tmt.shapes import generate_shape, write_glb

    out.mkdir(parents=True, exist_ok=True)
    library = load_library()
    rng = np.random.default_rng(seed)
    written: list[Path] = []
    with ShapeRenderer(size, library) as renderer:
        for category in CATEGORIES:
            print(f"demo: {category}: generating, assigning materials, rendering {views} views", file=sys.stderr)
            shape = generate_shape(category, seed=seed)
            glb = out / f"{category}.glb"
            write_glb(shape, glb)
            written.append(glb)
            vocab = vocabulary(category)
            mats = assign_materials(category, [p.label for p in shape.parts], library, rng)
            renderer.set_shape([RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape.parts, mats)])
            tiles = []
            for _ in range(views):
                camera = sample_camera(rng, shape.bounds())
                view = renderer.render_view(camera, sample_rig(rng))
                _, background = sample_background(rng, size)
                tiles.append(np.concatenate([composite(view.color, background), colorize_labels(view.labels)], axis=0))
            sheet = out / f"{category}_views.png"
            Image.fromarray(np.concatenate(tiles, axis=1)).save(sheet)
            cutout = out / f"{category}_cutout.png"
            Image.fromarray(unpremultiply(view.color)).save(cutout)
            written += [sheet, cutout]
            names = sorted({library.specs[m].name for m in mats})
            print(f"  {shape.family}: {len(shape.parts)} parts, {shape.face_count()} faces, materials {', '.join(names)}")
    return written


def _demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.service:
        from api.demo import run_service_demo

        return run_service_demo(out)
    if args.world:
        paths = run_world_demo(out, views=args.views, size=args.size, seed=args.seed)
        print("wrote:")
        for p in paths:
            print(f"  {p}")
        return 0
    from services.cli import run_transfer

    samples = Path(__file__).resolve().parents[1] / "samples"
    print(f"demo: transferring {samples / 'exemplar.jpg'} onto {samples / 'chair.glb'}", file=sys.stderr)
    return run_transfer(
        samples / "exemplar.jpg", samples / "chair.glb", out / "chair.glb",
        report=out / "report.json", previews=out / "previews",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser("demo", help="run the embedded default job on the bundled sample")
    demo.add_argument("--out", default="out/demo")
    demo.add_argument("--world", action="store_true", help="show the synthetic world instead of the transfer")
    demo.add_argument(
        "--service", action="store_true",
        help="start redis-server, a worker and the API on loopback, submit the sample over HTTP, stop them",
    )
    demo.add_argument("--views", type=int, default=3)
    demo.add_argument("--size", type=int, default=384)
    demo.add_argument("--seed", type=int, default=7)
    demo.set_defaults(func=_demo)
