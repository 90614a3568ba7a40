"""``tmt eval --real``: transfer real photos onto generated shapes and score each labelled part group.

Each image of the manifest (:mod:`tmt.eval.manifest`) goes through the product's pipeline
(``TransferPipeline.infer``) onto K segmented shapes of its category, generated from the held-out
half of the seed range (no training shape): from a fixed pool of seeds, the K that have the most of
the photo's labelled groups (ties: lower seed first), so a photo with arms meets shapes with arms.
With ``like`` the K come instead from held-out shapes of the families the manifest says look like
the object (a sofa photo on generated sofas and armchairs), the shapes a user would dress with it.

For every group the photo labels and the shape has:

* right or wrong: the group's predicted material category is the library category of the materials
  chosen for its parts, weighted by each part's pixels in the semantic projection (when none of the
  group shows, by face count); right when it is the label's;
* colour error: the shape rendered with its materials from the estimated camera (the previews'
  studio light), framed like the projection; over the pixels where the group shows in the projection
  and the photo's object mask holds, CIEDE2000 between the mean CIE Lab of the photo and of the render.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np
from PIL import Image

from services.colour_check import colour_error
from services.pipeline import FRAME, Inference, TransferOptions, TransferPipeline
from tmt.errors import InputError
from tmt.eval.groups import part_group
from tmt.eval.manifest import Manifest, RealImage
from tmt.shapes import generate_shape, write_glb

HELD_OUT = 2**31  # seeds from here on are in no training set
SHAPE_POOL = 24  # candidate seeds per category


@dataclass(frozen=True)
class PoolShape:
    seed: int
    family: str
    groups: frozenset[str]
    glb: bytes


@dataclass
class Transfer:
    """One photo on one shape: the JSON record, and the framed photo and result for the gallery."""

    record: dict
    photo: np.ndarray
    result: np.ndarray | None


def shape_pool(category: str, size: int = SHAPE_POOL, family: str | None = None) -> list[PoolShape]:
    """Held-out shapes of ``category``; with ``family`` forced, every seed gives one of that family."""
    pool = []
    for seed in range(HELD_OUT, HELD_OUT + size):
        shape = generate_shape(category, seed, family)
        groups = frozenset(g for g in (part_group(category, p.label) for p in shape.parts) if g)
        pool.append(PoolShape(seed, shape.family, groups, write_glb(shape, None)))
    return pool


def choose_shapes(pool: list[PoolShape], labelled: set[str], k: int) -> list[PoolShape]:
    """The k shapes with the most labelled groups (stable: lower seeds first among equals)."""
    return sorted(pool, key=lambda s: -len(s.groups & labelled))[:k]


def group_category(categories: list[str], weights: list[float]) -> str:
    """The material category with the most weight (ties: first seen)."""
    totals: dict[str, float] = {}
    for category, weight in zip(categories, weights):
        totals[category] = totals.get(category, 0.0) + weight
    return max(totals, key=totals.get)


class RealEvaluator:
    def __init__(self, models_dir, shapes_per_photo: int = 2) -> None:
        self.pipeline = TransferPipeline(models_dir=models_dir)
        self.pipeline.load_models()
        self.specs = self.pipeline.library.specs
        self.shapes_per_photo = shapes_per_photo
        self._pools: dict[str, list[PoolShape]] = {}
        self._family_pools: dict[tuple[str, str], list[PoolShape]] = {}
        # Both protocols meet the same image on the same shape where an entry names no look-alikes.
        self._done: dict[tuple[int, str, PoolShape], Transfer] = {}

    def close(self) -> None:
        self.pipeline.close()

    def shapes_for(self, image: RealImage, like: bool = False) -> list[PoolShape]:
        """The shapes a photo is scored on: from the category's pool, or (``like``) from its look-alike families."""
        if like and image.like:
            candidates = []
            for family in image.like:
                key = (image.category, family)
                if key not in self._family_pools:
                    self._family_pools[key] = shape_pool(image.category, family=family)
                candidates += self._family_pools[key]
            candidates.sort(key=lambda s: s.seed)  # several families: lower seeds first among equals
        else:
            if image.category not in self._pools:
                self._pools[image.category] = shape_pool(image.category)
            candidates = self._pools[image.category]
        return choose_shapes(candidates, set(image.groups), self.shapes_per_photo)

    def transfer(self, image: RealImage, shape: PoolShape, photo: bytes) -> Transfer:
        record = {
            "image": image.name,
            "entry": image.entry,
            "kind": image.kind,
            "object": image.object,
            "category": image.category,
            "shape_seed": shape.seed,
            "shape_family": shape.family,
        }
        options = TransferOptions(category=image.category, previews=False)
        try:
            inference = self.pipeline.infer(
                photo, shape.glb, options, photo_name=str(image.path), shape_name=f"seed {shape.seed}"
            )
        except InputError as err:  # the service would refuse it: no result, every labelled group is wrong
            record["error"] = err.code
            record["message"] = err.message
            record["groups"] = [
                {
                    "group": g,
                    "label": label["material"],
                    "colour": label["colour"],
                    "predicted": None,
                    "right": False,
                    "material": None,
                    "pixels": 0,
                    "ciede2000": None,
                    "ciede2000_library": None,
                }
                for g, label in image.groups.items()
                if g in shape.groups
            ]
            return Transfer(record, _thumbnail(photo), None)
        materials = [a.material_id for a in inference.assignments]
        library = self.pipeline.render_from_photo_view(inference, materials)  # without the colour match
        tints = [t[0] for t in self.pipeline.colour_tints(inference, [[m] for m in materials], library)]
        result = self.pipeline.render_from_photo_view(inference, materials, tints)
        record["azimuth_deg"] = round(inference.camera.azimuth_deg, 1)
        record["groups"] = self._score_groups(image, inference, materials, result, library)
        return Transfer(record, inference.prepared.rgb, result)

    def _score_groups(self, image: RealImage, inference: Inference, materials, result, library) -> list[dict]:
        shape, parts_map, mask = inference.shape, inference.projection.parts, inference.prepared.mask
        members: dict[str, list[int]] = {}
        for i, part in enumerate(shape.parts):
            group = part_group(shape.category, part.label)
            if group in image.groups:
                members.setdefault(group, []).append(i)
        out = []
        for group, label in image.groups.items():
            if group not in members:
                continue
            idx = members[group]
            pixels = [int((parts_map == i).sum()) for i in idx]
            weights = pixels if sum(pixels) else [len(shape.parts[i].mesh.faces) for i in idx]
            predicted = group_category([self.specs[materials[i]].category for i in idx], weights)
            main = idx[int(np.argmax(weights))]
            where = np.isin(parts_map, idx) & mask
            out.append(
                {
                    "group": group,
                    "label": label["material"],
                    "colour": label["colour"],
                    "predicted": predicted,
                    "right": predicted == label["material"],
                    "material": self.specs[materials[main]].name,
                    "pixels": int(sum(pixels)),
                    "ciede2000": _round(colour_error(inference.prepared.rgb, result, where)),
                    "ciede2000_library": _round(colour_error(inference.prepared.rgb, library, where)),
                }
            )
        return out

    def evaluate(self, manifest: Manifest, log=None, like: bool = False) -> list[Transfer]:
        """Every image on its shapes (``like``: the look-alike families' shapes, where the entry names them)."""
        transfers, started = [], time.perf_counter()
        for n, image in enumerate(manifest.images):
            photo = image.path.read_bytes()
            for shape in self.shapes_for(image, like):
                key = (image.entry, image.name, shape)
                if key not in self._done:
                    self._done[key] = self.transfer(image, shape, photo)
                transfers.append(self._done[key])
            if log:
                log(f"[{n + 1}/{len(manifest.images)}] {image.name} ({time.perf_counter() - started:.0f} s)")
        return transfers


def _thumbnail(photo: bytes) -> np.ndarray:
    """The photo as it is, padded square over white at FRAME px (for the gallery; white if unreadable)."""
    try:
        image = Image.open(io.BytesIO(photo)).convert("RGB")
    except (OSError, ValueError, Image.DecompressionBombError):
        return np.full((FRAME, FRAME, 3), 255, np.uint8)
    image.thumbnail((FRAME, FRAME))
    square = Image.new("RGB", (FRAME, FRAME), (255, 255, 255))
    square.paste(image, ((FRAME - image.width) // 2, (FRAME - image.height) // 2))
    return np.asarray(square)


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 2)
