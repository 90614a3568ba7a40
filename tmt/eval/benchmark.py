"""The held-out benchmark: exemplar photos and target shapes that no network was trained on.

Each pair is an exemplar shape A, rendered as a photo with its materials, and a target shape B of the
same category, in one of three groups:

* ``same_family``: B of A's structural family;
* ``different_family``: B of another family (its part set differs, as between real furniture);
* ``different_parts``: B of A's family, with the parts of one or two labels removed from A (the
  exemplar lacks parts the shape has) or from B (the exemplar has parts the shape lacks), alternately.

The ground truth for B is the paper's matching (:func:`tmt.data.pairs.transfer_materials`): a part
whose label A has takes A's material for it; that is where Mat-acc, Cat-acc and Mat-dis are defined.
Shapes are drawn from the held-out half of the seed range (the training pairs use the other half)
with their own seed stream, so no benchmark shape is in any training set. Everything follows from
``BenchmarkConfig``: the same config gives the same pairs, so figures compare from run to run.

A pair directory holds ``photo.png`` (the exemplar render over its background, full frame),
``photo_labels.png`` (A's label ids, pixel-exact), ``photo_mirrored.png`` and ``photo_unseen_light.png``
(the robustness variants), ``shape.glb`` (B) and ``pair.json`` (written last; a resumed build
keeps pairs that have it).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from tmt.data.assign import assign_part_materials
from tmt.data.pairs import target_camera, transfer_materials
from tmt.labels import CATEGORIES, vocabulary
from tmt.render.backgrounds import composite, sample_background
from tmt.render.camera import Camera, sample_camera
from tmt.render.lights import Light, LightRig, sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.shapes import FAMILIES, Shape, generate_shape, write_glb

GROUPS = ("same_family", "different_family", "different_parts")
_SEED_HALF = 2**31
_STREAM = 11  # the benchmark's own seed stream (training pairs use 7 and 8)


@dataclass(frozen=True)
class BenchmarkConfig:
    pairs_per_group: int = 20  # per category and group
    seed: int = 20261212
    size: int = 256  # photo size in pixels
    categories: tuple[str, ...] = CATEGORIES
    # False draws the shapes from the training half of the seed range: pairs to fine-tune on
    # (training.material.translated_pairs), never to evaluate on.
    held_out: bool = True
    robustness_photos: bool = True  # the mirrored and unseen-light photos

    def pair_ids(self) -> list[tuple[str, str, int]]:
        return [(c, g, k) for c in self.categories for g in GROUPS for k in range(self.pairs_per_group)]


def pair_id(category: str, group: str, k: int) -> str:
    return f"{category}_{group}_{k:03d}"


def unseen_rig() -> LightRig:
    """Lighting unlike any training rig: one saturated green-blue light from low behind, almost no ambient."""
    return LightRig(
        "unseen_low_teal",
        0.04,
        (
            Light("point", (0.2, 0.9, 0.8), 14.0, (0.7, -0.5, -0.4), 2.0),
            Light("directional", (1.0, 0.35, 0.2), 0.8, (-0.9, 0.2, 0.3)),
        ),
    )


def _drop_labels(shape: Shape, rng: np.random.Generator) -> tuple[Shape, list[str]]:
    """``shape`` without every part of one or two of its labels (never all of them)."""
    # The label with the largest extent (a seat, a tabletop, a mattress) stays: without it the
    # exemplar would not read as the category any more.
    extent = {}
    for p in shape.parts:
        extent[p.label] = extent.get(p.label, 0.0) + float(np.prod(np.ptp(p.mesh.bounds, axis=0) + 1e-3))
    labels = sorted(extent, key=extent.get)[:-1]
    count = min(len(labels), int(rng.integers(1, 3)))
    if count < 1:
        return shape, []
    dropped = [labels[i] for i in rng.choice(len(labels), count, replace=False)]
    return replace(shape, parts=[p for p in shape.parts if p.label not in dropped]), dropped


def _shapes(category: str, group: str, k: int, seed: int, held_out: bool = True) -> tuple[Shape, Shape, dict]:
    seq = np.random.SeedSequence([seed, _STREAM, CATEGORIES.index(category), GROUPS.index(group), k])
    raw = seq.generate_state(3)
    half = _SEED_HALF if held_out else 0
    seed_a, seed_b = (int(r) % _SEED_HALF + half for r in raw[:2])
    rng = np.random.default_rng(int(raw[2]))
    shape_a = generate_shape(category, seed=seed_a)
    info: dict = {"seed_a": seed_a, "seed_b": seed_b}
    families = FAMILIES[category]
    if group == "different_family" and len(families) > 1:
        others = [f for f in families if f != shape_a.family]
        family_b = others[int(rng.integers(len(others)))]
    else:
        family_b = shape_a.family
    shape_b = generate_shape(category, seed=seed_b, family=family_b)
    if group == "different_parts":
        if k % 2 == 0:
            shape_a, dropped = _drop_labels(shape_a, rng)
            info["exemplar_lacks"] = dropped
        else:
            shape_b, dropped = _drop_labels(shape_b, rng)
            info["shape_lacks"] = dropped
    return shape_a, shape_b, info


def build_pair(
    config: BenchmarkConfig, category: str, group: str, k: int, out: Path, renderer, library
) -> dict:
    from tmt.render.lights import RIGS

    pid = pair_id(category, group, k)
    pair_dir = out / pid
    pair_dir.mkdir(parents=True, exist_ok=True)
    vocab = vocabulary(category)
    shape_a, shape_b, info = _shapes(category, group, k, config.seed, config.held_out)
    rng = np.random.default_rng(
        [config.seed, _STREAM, 99, CATEGORIES.index(category), GROUPS.index(group), k]
    )
    labels_a, labels_b = [p.label for p in shape_a.parts], [p.label for p in shape_b.parts]
    materials_a = assign_part_materials(category, shape_a.parts, library, rng)
    own_b = assign_part_materials(category, shape_b.parts, library, rng)
    materials_b, sources = transfer_materials(category, labels_a, materials_a, labels_b, own_b)
    camera_a = sample_camera(rng, shape_a.bounds())
    camera_b = target_camera(camera_a, shape_a.bounds(), shape_b.bounds())
    rig = sample_rig(rng, str(rng.choice(RIGS)))
    background_kind, background = sample_background(rng, config.size)

    from PIL import Image

    renderer.set_shape(
        [RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape_a.parts, materials_a)]
    )
    view = renderer.render_view(camera_a, rig)
    photo = composite(view.color, background)
    Image.fromarray(photo).save(pair_dir / "photo.png")
    Image.fromarray(view.labels).save(pair_dir / "photo_labels.png")
    if config.robustness_photos:
        # A left-right mirrored photo: the object seen from -azimuth, mirrored, the pose network's commonest failure.
        Image.fromarray(np.ascontiguousarray(photo[:, ::-1])).save(pair_dir / "photo_mirrored.png")
        unseen, _ = renderer.render_color(camera_a, unseen_rig())
        Image.fromarray(composite(unseen, background)).save(pair_dir / "photo_unseen_light.png")
    write_glb(shape_b, pair_dir / "shape.glb")

    def parts(shape: Shape, materials, srcs=None) -> list[dict]:
        return [
            {
                "name": p.name,
                "label": p.label,
                "material_id": int(m),
                **({"source": srcs[i]} if srcs is not None else {}),
            }
            for i, (p, m) in enumerate(zip(shape.parts, materials))
        ]

    record = {
        "pair_id": pid,
        "category": category,
        "group": group,
        **info,
        "exemplar": {"family": shape_a.family, "parts": parts(shape_a, materials_a)},
        "target": {"family": shape_b.family, "parts": parts(shape_b, materials_b, sources)},
        "camera": camera_a.to_json(),
        "target_camera": camera_b.to_json(),
        "light_rig": rig.to_json(),
        "background": background_kind,
    }
    (pair_dir / "pair.json").write_text(json.dumps(record, indent=1))
    return record


def _with_defaults(settings: dict) -> dict:
    """A manifest's settings with the fields added to ``BenchmarkConfig`` since it was written at their defaults."""
    defaults = json.loads(json.dumps(asdict(BenchmarkConfig())))
    return {**settings, "config": {**defaults, **settings.get("config", {})}}


def build_benchmark(config: BenchmarkConfig, out: str | Path, library=None, log=None) -> list[dict]:
    """Build (or resume) the benchmark in ``out``; returns the pair records in a fixed order."""
    from tmt.materials import load_library

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "manifest.json"
    settings = {"config": asdict(config), "format": 1}
    if manifest.exists() and _with_defaults(json.loads(manifest.read_text())) != json.loads(json.dumps(settings)):
        raise ValueError(
            f"{out} holds a benchmark built with other settings; remove it or choose another --data"
        )
    manifest.write_text(json.dumps(settings, indent=1))
    library = library or load_library()
    records = []
    renderer = None
    for category, group, k in config.pair_ids():
        done = out / pair_id(category, group, k) / "pair.json"
        if done.exists():
            records.append(json.loads(done.read_text()))
            continue
        renderer = renderer or ShapeRenderer(config.size, library)
        records.append(build_pair(config, category, group, k, out, renderer, library))
        if log:
            log(f"built {records[-1]['pair_id']}")
    if renderer is not None:
        renderer.close()
    return records


def exemplar_truth(pair_dir: Path, record: dict, box, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The exemplar's true label ids in the framed photo's frame (``box`` of ``prepare_photo``, at ``size``) and a
    lookup from label id to the exemplar's material for it (-1: none); ``lookup[labels]`` is the material map."""
    from PIL import Image

    from tmt.vision.crop import crop_resize

    labels = crop_resize(np.array(Image.open(pair_dir / "photo_labels.png")), box, size, nearest=True)
    vocab = vocabulary(record["category"])
    lookup = np.full(256, -1, np.int64)
    for part in record["exemplar"]["parts"]:
        lookup[vocab.id_of(part["label"])] = part["material_id"]
    return labels, lookup


def dominant_material(material_map: np.ndarray, mask: np.ndarray, area: int) -> int | None:
    """The most common true material under a region of ``area`` pixels, None unless half of it is on the object."""
    values = material_map[mask]
    values = values[values >= 0]
    if len(values) == 0 or len(values) < area // 2:
        return None
    return int(Counter(values.tolist()).most_common(1)[0][0])


def camera_from(record: dict, key: str = "target_camera") -> Camera:
    return Camera.from_json(record[key])
