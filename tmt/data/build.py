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
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from tmt.data.assign import assign_materials
from tmt.errors import InputError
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

    def shape_seed(self, index: int) -> int:
        return int(np.random.SeedSequence([self.seed, index]).generate_state(1)[0])

    def shape_id(self, index: int) -> str:
        return f"{self.category}_{index:05d}"

    def is_test(self, index: int) -> bool:
        return index % self.test_every == self.test_every - 1


def _write_png(path: Path, image: np.ndarray) -> None:
    """Write atomically, so an interrupted build never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp.png")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGBA2BGRA if image.shape[2] == 4 else cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(tmp), image):
        raise OSError(f"could not write {path}")
    os.replace(tmp, path)


def _write_json(path: Path, data: object) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, path)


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
    shape = generate_shape(config.category, seed=seed)
    write_glb(shape, shape_dir / "shape.glb")

    vocab = vocabulary(config.category)
    labels = [p.label for p in shape.parts]
    materials = assign_materials(config.category, labels, library, rng)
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
    _write_json(shape_dir / "assignment.json", assignment)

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
        _write_png(shape_dir / f"{stem}_color.png", color)
        _write_png(shape_dir / f"{stem}_label.png", rendered.labels)
        depth_mm = np.clip(np.round(rendered.depth * 1000.0), 0, 65535).astype(np.uint16)
        _write_png(shape_dir / f"{stem}_depth.png", depth_mm)
        _write_png(shape_dir / f"{stem}_mask.png", (rendered.mask * 255).astype(np.uint8))
        _write_json(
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
    _write_json(shape_dir / "done.json", record)
    return record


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
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    manifest = {"config": asdict(config), "format": 1}
    if manifest_path.exists():
        existing = json.loads(manifest_path.read_text())
        if existing != manifest:
            raise InputError(
                str(manifest_path), "data_build_mismatch",
                f"the directory holds a build with other settings ({existing.get('config')}); use another --out",
            )
    else:
        _write_json(manifest_path, manifest)

    library = library or load_library()
    records, built, started = [], 0, time.perf_counter()
    with ShapeRenderer(config.size, library) as renderer:
        for index in range(config.shapes):
            done_path = out / config.shape_id(index) / "done.json"
            skipped = done_path.exists()
            if skipped:
                record = json.loads(done_path.read_text())
            else:
                record = build_shape(config, index, out, renderer, library)
                built += 1
            records.append(record)
            if progress:
                progress(index + 1, config.shapes, record, skipped)
    elapsed = time.perf_counter() - started
    split = {
        "train": [r["shape_id"] for r in records if r["split"] == "train"],
        "test": [r["shape_id"] for r in records if r["split"] == "test"],
    }
    _write_json(out / "split.json", split)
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
