"""Training data: generated shapes with grouped materials, rendered from sampled cameras.

Layout of a build directory::

    manifest.json                 the build's settings (a resumed build must match them)
    split.json                    {"train": [shape ids], "test": [shape ids]}, split by shape
    <shape_id>/shape.glb          the segmented shape (the service's input convention)
    <shape_id>/assignment.json    part -> label, label id, material id / name / category
    <shape_id>/<view>_color.png   sRGB photo-like render (RGBA when the view is a cut-out)
    <shape_id>/<view>_label.png   uint8 part-label ids, 0 = background (pixel-exact)
    <shape_id>/<view>_depth.png   uint16 depth in millimetres, 0 = background
    <shape_id>/<view>_mask.png    uint8 object mask, 0 or 255
    <shape_id>/<view>_camera.json camera, light rig and background of the view
    <shape_id>/done.json          written last: the shape is complete (resume skips it)
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from tmt.data.assign import assign_part_materials
from tmt.data.resumable import open_build, run_items, write_json, write_png, write_split
from tmt.labels import vocabulary
from tmt.render.backgrounds import composite, sample_background
from tmt.render.camera import sample_camera
from tmt.render.lights import sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer

CUTOUT_SHARE = 0.2  # share of views written as an alpha cut-out instead of over a background


@dataclass(frozen=True)
class BuildConfig:
    category: str
    shapes: int
    views: int
    seed: int
    size: int = 256
    test_every: int = 10  # every n-th shape goes to the test split (the paper's 10:1)
    family: str | None = None  # one structural family for every shape (None: drawn per shape)

    def shape_seed(self, index: int) -> int:
        return int(np.random.SeedSequence([self.seed, index]).generate_state(1)[0])

    def shape_id(self, index: int) -> str:
        return f"{self.category}_{index:05d}"

    def is_test(self, index: int) -> bool:
        return index % self.test_every == self.test_every - 1


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """(h, w, 4) premultiplied uint8 -> straight alpha, as PNG viewers expect."""
    alpha = rgba[..., 3:4].astype(np.float32)
    rgb = np.where(alpha > 0, rgba[..., :3].astype(np.float32) * 255.0 / np.maximum(alpha, 1.0), 0.0)
    return np.concatenate([np.clip(rgb + 0.5, 0, 255).astype(np.uint8), rgba[..., 3:4]], axis=2)


def build_shape(config: BuildConfig, index: int, out: Path, renderer: ShapeRenderer, library) -> dict:
    """Generate, assign, render and write one shape's files; returns its done record."""
    from tmt.shapes import generate_shape, write_glb

    shape_dir = out / config.shape_id(index)
    shape_dir.mkdir(parents=True, exist_ok=True)
    seed = config.shape_seed(index)
    rng = np.random.default_rng(seed)
    shape = generate_shape(config.category, seed=seed, family=config.family)
    write_glb(shape, shape_dir / "shape.glb")

    vocab = vocabulary(config.category)
    materials = assign_part_materials(config.category, shape.parts, library, rng)
    assignment = {
        p.name: {
            "label": p.label,
            "label_id": vocab.id_of(p.label),
            "material_id": m,
            "material_name": library.specs[m].name,
            "material_category": library.specs[m].category,
        }
        for p, m in zip(shape.parts, materials)
    }
    write_json(shape_dir / "assignment.json", assignment)

    renderer.set_shape(
        [RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape.parts, materials)]
    )
    bounds = shape.bounds()
    for view in range(config.views):
        camera = sample_camera(rng, bounds)
        rig = sample_rig(rng)
        rendered = renderer.render_view(camera, rig)
        cutout = bool(rng.random() < CUTOUT_SHARE)
        if cutout:
            background_kind, color = "cutout", unpremultiply(rendered.color)
        else:
            background_kind, background = sample_background(rng, config.size)
            color = composite(rendered.color, background)
        stem = f"{view:02d}"
        write_png(shape_dir / f"{stem}_color.png", color)
        write_png(shape_dir / f"{stem}_label.png", rendered.labels)
        depth_mm = np.clip(np.round(rendered.depth * 1000.0), 0, 65535).astype(np.uint16)
        write_png(shape_dir / f"{stem}_depth.png", depth_mm)
        write_png(shape_dir / f"{stem}_mask.png", (rendered.mask * 255).astype(np.uint8))
        write_json(
            shape_dir / f"{stem}_camera.json",
            {"camera": camera.to_json(), "light_rig": rig.to_json(), "background": background_kind},
        )
    record = {
        "shape_id": config.shape_id(index),
        "family": shape.family,
        "seed": seed,
        "split": "test" if config.is_test(index) else "train",
        "parts": len(shape.parts),
        "faces": shape.face_count(),
        "views": config.views,
    }
    write_json(shape_dir / "done.json", record)
    return record


def build_category(data_dir: Path) -> str:
    """The category a build directory was made for (its manifest's)."""
    return json.loads((Path(data_dir) / "manifest.json").read_text())["config"]["category"]


def build_dataset(
    config: BuildConfig,
    out: str | Path,
    *,
    library=None,
    progress: Callable[[int, int, dict, bool], None] | None = None,
) -> dict:
    """Build (or resume) a training set in ``out``; returns a summary with timings.

    ``progress(done, total, record, skipped)`` is called after every shape.
    """
    from tmt.materials import load_library

    out = Path(out)
    settings = asdict(config)
    if config.family is None:
        del settings["family"]  # builds from before the option resume unchanged
    open_build(out, {"config": settings, "format": 1})
    library = library or load_library()
    with ShapeRenderer(config.size, library) as renderer:
        records, built, elapsed = run_items(
            config.shapes,
            lambda index: out / config.shape_id(index) / "done.json",
            Path.exists,
            lambda index: build_shape(config, index, out, renderer, library),
            progress,
        )
    split = write_split(out, records, "shape_id")
    return {
        "out": str(out),
        "shapes": len(records),
        "built": built,
        "resumed": len(records) - built,
        "views": built * config.views,
        "seconds": round(elapsed, 3),
        "views_per_second": round(built * config.views / elapsed, 3) if built else None,
        "train": len(split["train"]),
        "test": len(split["test"]),
    }


def print_progress(done: int, total: int, record: dict, skipped: bool) -> None:
    state = "kept" if skipped else "built"
    print(f"[{done}/{total}] {record['shape_id']} {record['family']} ({state})", file=sys.stderr, flush=True)
