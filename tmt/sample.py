"""The bundled sample: a generated chair GLB and an exemplar photo of another chair.

``samples/`` holds the committed output of ``tmt sample --out samples`` (deterministic), so
``make demo`` runs without generating anything; the exemplar is a render of a chair of
another structural family, over a white studio backdrop, saved as a JPEG like a product photo.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image

SHAPE = ("chair", 2024, "four_leg")
EXEMPLAR = ("chair", 77, "armchair")
PHOTO_SIZE = 512


def make_sample(out: Path) -> dict:
    from tmt.data.assign import assign_materials
    from tmt.labels import vocabulary
    from tmt.materials import load_library
    from tmt.render.backgrounds import composite, sample_background
    from tmt.render.camera import Camera, framing_distance
    from tmt.render.lights import sample_rig
    from tmt.render.renderer import RenderPart, ShapeRenderer
    from tmt.shapes import generate_shape, write_glb

    out.mkdir(parents=True, exist_ok=True)
    library = load_library()
    shape = generate_shape(SHAPE[0], seed=SHAPE[1], family=SHAPE[2])
    write_glb(shape, out / "chair.glb")

    exemplar = generate_shape(EXEMPLAR[0], seed=EXEMPLAR[1], family=EXEMPLAR[2])
    rng = np.random.default_rng(EXEMPLAR[1])
    labels = [p.label for p in exemplar.parts]
    materials = assign_materials("chair", labels, library, rng)
    vocab = vocabulary("chair")
    bounds = exemplar.bounds()
    radius = float(np.linalg.norm(bounds[1] - bounds[0]) / 2.0)
    camera = Camera(35.0, 15.0, framing_distance(radius, 40.0, 0.9), 40.0, tuple(map(float, bounds.mean(axis=0))))
    with ShapeRenderer(PHOTO_SIZE, library) as renderer:
        renderer.set_shape([RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(exemplar.parts, materials)])
        rgba, _ = renderer.render_color(camera, sample_rig(rng, "studio"))
    _, background = sample_background(rng, PHOTO_SIZE, "studio_white")
    Image.fromarray(composite(rgba, background)).save(out / "exemplar.jpg", quality=90)
    truth = {
        "exemplar": {"family": exemplar.family, "seed": EXEMPLAR[1], "camera": camera.to_json()},
        "materials": {
            label: {"material_id": m, "material_name": library.specs[m].name, "category": library.specs[m].category}
            for label, m in zip(labels, materials)
        },
    }
    (out / "exemplar_truth.json").write_text(json.dumps(truth, indent=2, sort_keys=True))
    return truth


def _sample(args: argparse.Namespace) -> int:
    make_sample(Path(args.out))
    print(f"wrote {args.out}/chair.glb, exemplar.jpg, exemplar_truth.json")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sample", help="(re)make the bundled sample: a chair GLB and an exemplar photo")
    p.add_argument("--out", default="samples")
    p.set_defaults(func=_sample)
