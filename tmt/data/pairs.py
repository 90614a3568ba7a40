"""Image-translation pairs: an exemplar photo of shape A and the semantic projection of another shape B.

The paper trains its translation network on quadruples (O_c, O_s, P_c, P_s) (section 4.1): an
exemplar photo P_c with its part labels P_s, and a target's semantic projection O_s with the
colour image O_c it "should" have. Real photos have no O_c; here it is rendered: B drawn from
B's camera with, for every part of B, A's material for the same label if A has that label, else
A's material of the same material group (:func:`tmt.data.assign.material_group`), else B's own.
B is usually of another structural family than A, which is what the network must bridge.

Layout of a pairs directory::

    manifest.json              the build's settings (a resumed build must match them)
    split.json                 {"train": [pair ids], "test": [pair ids]}, split by pair index
    <pair_id>/P_c.png          exemplar photo, (size, size, 3) uint8 sRGB (cut-outs over white)
    <pair_id>/P_s.png          exemplar part-label ids, (size, size) uint8, 0 = background
    <pair_id>/P_mask.png       exemplar object mask, 0 or 255
    <pair_id>/O_s.png          target semantic projection: B's label ids, uint8
    <pair_id>/O_mask.png       target object mask, 0 or 255
    <pair_id>/O_c.png          ground-truth translated colour: B with A's materials, uint8 sRGB
    <pair_id>/pair.json        written last (resume skips a pair that has it): seeds, families,
                               cameras, rig, background, both part -> material maps, label matches

Every image is cropped to a square around its own object mask (:func:`tmt.vision.crop.object_box`,
the framing used everywhere) and resized to ``size``; label maps and masks with nearest neighbour.
Test pairs draw both shapes from a seed range disjoint from the training pairs' range, so no test
shape is ever seen in training.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from tmt.data.assign import assign_part_materials, material_group
from tmt.data.build import CUTOUT_SHARE
from tmt.data.resumable import open_build, run_items, write_json, write_png, write_split
from tmt.errors import InputError
from tmt.labels import vocabulary
from tmt.render.backgrounds import composite, sample_background
from tmt.render.camera import Camera, framing_distance, sample_camera
from tmt.render.lights import sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.vision.crop import crop_resize, object_box

IMAGE_FILES = ("P_c.png", "P_s.png", "P_mask.png", "O_s.png", "O_mask.png", "O_c.png")
DONE_FILE = "pair.json"
SAME_FAMILY_SHARE = 0.25  # share of pairs whose target has the exemplar's family (the rest: another family)
_SEED_HALF = 2**31  # train shapes use seeds in [0, 2^31), test shapes [2^31, 2^32)


@dataclass(frozen=True)
class PairsConfig:
    category: str
    pairs: int
    seed: int
    size: int = 128
    render_scale: int = 2  # render at size * render_scale, so the object crop is downsampled, not blown up
    test_every: int = 10  # every n-th pair is a test pair

    def is_test(self, index: int) -> bool:
        return index % self.test_every == self.test_every - 1

    def pair_id(self, index: int) -> str:
        return f"{self.category}_pair_{index:05d}"

    def pair_seed(self, index: int) -> int:
        return int(np.random.SeedSequence([self.seed, 7, index]).generate_state(1)[0])

    def shape_seed(self, index: int, role: int) -> int:
        """Seed of the exemplar (role 0) or target (role 1) shape, in the split's own half of the range."""
        raw = int(np.random.SeedSequence([self.seed, 8, index, role]).generate_state(1)[0])
        return raw % _SEED_HALF + (_SEED_HALF if self.is_test(index) else 0)


def target_camera(camera: Camera, bounds_a: np.ndarray, bounds_b: np.ndarray) -> Camera:
    """The exemplar's camera moved onto B: same azimuth, elevation and lens, aimed at B's centre, B framed alike.

    (The paper projects B with the pose estimated from the photo; crops to each object's own box
    remove the remaining distance and offset differences.)
    """
    radius_a = float(np.linalg.norm(bounds_a[1] - bounds_a[0]) / 2.0)
    radius_b = float(np.linalg.norm(bounds_b[1] - bounds_b[0]) / 2.0)
    fill = framing_distance(radius_a, camera.fov_deg) / camera.distance
    distance = framing_distance(radius_b, camera.fov_deg, fill=fill)
    centre = tuple(float(v) for v in bounds_b.mean(axis=0))
    return Camera(camera.azimuth_deg, camera.elevation_deg, round(distance, 4), camera.fov_deg, centre)


def transfer_materials(
    category: str, labels_a: list[str], materials_a: list[int], labels_b: list[str], own_b: list[int]
) -> tuple[list[int], list[str]]:
    """B's materials after the paper's matching: same label, else same material group, else B's own.

    Returns (material id per part of B, how each was found: ``label`` / ``group`` / ``own``).
    """
    by_label = {lab: m for lab, m in zip(labels_a, materials_a)}
    by_group: dict[str, int] = {}
    for lab, m in zip(labels_a, materials_a):
        by_group.setdefault(material_group(category, lab), m)
    out, how = [], []
    for lab, own in zip(labels_b, own_b):
        group = material_group(category, lab)
        if lab in by_label:
            out.append(by_label[lab])
            how.append("label")
        elif group in by_group:
            out.append(by_group[group])
            how.append("group")
        else:
            out.append(own)
            how.append("own")
    return out, how


def _crop_set(color: np.ndarray, labels: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crop (h, w, 3) colour and (h, w) labels around the labels' object mask -> colour, labels, mask (size²)."""
    box = object_box(labels > 0)
    c = crop_resize(color, box, size, fill=255)
    lab = crop_resize(labels, box, size, nearest=True)
    return c, lab, ((lab > 0) * 255).astype(np.uint8)


def build_pair(config: PairsConfig, index: int, out: Path, renderer: ShapeRenderer, library) -> dict:
    """Generate, render, crop and write one pair; returns its record (also written as pair.json)."""
    from tmt.shapes import FAMILIES, generate_shape

    pair_dir = out / config.pair_id(index)
    pair_dir.mkdir(parents=True, exist_ok=True)
    category, vocab = config.category, vocabulary(config.category)
    rng = np.random.default_rng(config.pair_seed(index))
    seed_a, seed_b = config.shape_seed(index, 0), config.shape_seed(index, 1)
    shape_a = generate_shape(category, seed=seed_a)
    families = FAMILIES[category]
    if rng.random() < SAME_FAMILY_SHARE or len(families) == 1:
        family_b = shape_a.family
    else:
        others = [f for f in families if f != shape_a.family]
        family_b = others[int(rng.integers(len(others)))]
    shape_b = generate_shape(category, seed=seed_b, family=family_b)

    labels_a = [p.label for p in shape_a.parts]
    labels_b = [p.label for p in shape_b.parts]
    materials_a = assign_part_materials(category, shape_a.parts, library, rng)
    own_b = assign_part_materials(category, shape_b.parts, library, rng)
    materials_b, how = transfer_materials(category, labels_a, materials_a, labels_b, own_b)

    render_size = config.size * config.render_scale
    camera_a = sample_camera(rng, shape_a.bounds())
    camera_b = target_camera(camera_a, shape_a.bounds(), shape_b.bounds())
    rig = sample_rig(rng)
    cutout = bool(rng.random() < CUTOUT_SHARE)
    if cutout:
        background_kind, background = "cutout", np.full((render_size, render_size, 3), 255, np.uint8)
    else:
        # One background image for both: O_c's background is then as predictable as P_c's.
        background_kind, background = sample_background(rng, render_size)

    renderer.set_shape(
        [RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape_a.parts, materials_a)]
    )
    view_a = renderer.render_view(camera_a, rig)
    renderer.set_shape(
        [RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape_b.parts, materials_b)]
    )
    view_b = renderer.render_view(camera_b, rig)

    p_c, p_s, p_mask = _crop_set(composite(view_a.color, background), view_a.labels, config.size)
    o_c, o_s, o_mask = _crop_set(composite(view_b.color, background), view_b.labels, config.size)
    for name, image in (
        ("P_c", p_c),
        ("P_s", p_s),
        ("P_mask", p_mask),
        ("O_s", o_s),
        ("O_mask", o_mask),
        ("O_c", o_c),
    ):
        write_png(pair_dir / f"{name}.png", image)

    def part_map(shape, materials, sources=None) -> dict:
        parts = {}
        for i, (p, m) in enumerate(zip(shape.parts, materials)):
            parts[p.name] = {
                "label": p.label,
                "label_id": vocab.id_of(p.label),
                "material_id": int(m),
                "material_name": library.specs[m].name,
            }
            if sources is not None:
                parts[p.name]["source"] = sources[i]  # label / group / own
        return parts

    ids_b = sorted({vocab.id_of(lab) for lab in labels_b})
    matched = sorted({vocab.id_of(lab) for lab, h in zip(labels_b, how) if h == "label"})
    record = {
        "pair_id": config.pair_id(index),
        "index": index,
        "split": "test" if config.is_test(index) else "train",
        "pair_seed": config.pair_seed(index),
        "exemplar": {"seed": seed_a, "family": shape_a.family, "parts": part_map(shape_a, materials_a)},
        "target": {"seed": seed_b, "family": shape_b.family, "parts": part_map(shape_b, materials_b, how)},
        "camera": camera_a.to_json(),
        "target_camera": camera_b.to_json(),
        "light_rig": rig.to_json(),
        "background": background_kind,
        "exemplar_label_ids": sorted({vocab.id_of(lab) for lab in labels_a}),
        "target_label_ids": ids_b,
        "matched_label_ids": matched,  # B's labels that A also has (their material is A's)
        "visible": {
            "P_s": sorted(int(v) for v in np.unique(p_s) if v),
            "O_s": sorted(int(v) for v in np.unique(o_s) if v),
        },
    }
    write_json(pair_dir / DONE_FILE, record)
    return record


def build_pairs(
    config: PairsConfig,
    out: str | Path,
    *,
    library=None,
    progress: Callable[[int, int, dict, bool], None] | None = None,
) -> dict:
    """Build (or resume) translation pairs in ``out``; returns a summary with timings (pairs/s).

    ``progress(done, total, record, skipped)`` is called after every pair.
    """
    from tmt.materials import load_library

    if config.category not in ("chair", "table", "bed"):
        raise InputError("category", "unknown_category", f"unknown category {config.category!r}")
    out = Path(out)
    open_build(out, {"config": asdict(config), "format": 1, "kind": "translation_pairs"}, "pairs")
    library = library or load_library()
    with ShapeRenderer(config.size * config.render_scale, library) as renderer:
        records, built, elapsed = run_items(
            config.pairs,
            lambda index: out / config.pair_id(index) / DONE_FILE,
            lambda done: done.exists() and all((done.parent / f).exists() for f in IMAGE_FILES),
            lambda index: build_pair(config, index, out, renderer, library),
            progress,
        )
    split = write_split(out, records, "pair_id")
    matched_share = [len(r["matched_label_ids"]) / max(len(r["target_label_ids"]), 1) for r in records]
    return {
        "out": str(out),
        "pairs": len(records),
        "built": built,
        "resumed": len(records) - built,
        "seconds": round(elapsed, 3),
        "pairs_per_second": round(built / elapsed, 3) if built and elapsed > 0 else None,
        "train": len(split["train"]),
        "test": len(split["test"]),
        "cross_family_share": round(
            float(np.mean([r["exemplar"]["family"] != r["target"]["family"] for r in records])), 3
        )
        if records
        else None,
        "matched_label_share": round(float(np.mean(matched_share)), 3) if records else None,
    }


def print_progress(done: int, total: int, record: dict, skipped: bool) -> None:
    state = "kept" if skipped else "built"
    print(
        f"[{done}/{total}] {record['pair_id']} {record['exemplar']['family']} -> {record['target']['family']} "
        f"({len(record['matched_label_ids'])}/{len(record['target_label_ids'])} labels matched, {state})",
        file=sys.stderr,
        flush=True,
    )


__all__ = [
    "PairsConfig",
    "build_pair",
    "build_pairs",
    "print_progress",
    "target_camera",
    "transfer_materials",
]
