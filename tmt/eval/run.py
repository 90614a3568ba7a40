"""Run every method on every benchmark pair and collect what the tables, plots and gallery need.

For each pair: our method end to end (``TransferPipeline.infer``), the two baselines on the same
photo separation, pose and projection, the image metric for each, Table 1's predictions on the
exemplar's true part regions (synthetic pairs), Table 2's on the two translated pairs with the
predictors before and after fine-tuning, and, for the robustness group, our method on the mirrored
photo and on the photo under unseen lighting.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.colour_check import over_white
from services.models import ModelError, load_model
from services.oversegment import material_regions
from services.photo_segmentation import segmentation_model_name
from services.pipeline import TransferOptions, TransferPipeline, assign_from
from services.predict import predict_regions
from tmt.eval.baselines import (
    MIN_REGION_PX,
    align,
    photoshape,
    photoshape_plus,
    pretrained_segmentation,
    unet_segmentation,
)
from tmt.eval.benchmark import camera_from, dominant_material, exemplar_truth
from tmt.eval.floors import FLOORS, Floors
from tmt.eval.metrics import lab_distance, part_scores, rig_from_json
from tmt.labels import vocabulary
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.vision.crop import resize_mask, resize_rgb

# "ours" is the product's result, its materials tinted to the photo's colour (services.colour_match);
# "ours_library_colours" is the same materials as the library has them.
METHODS = ("ours", "ours_library_colours", "photoshape", "photoshape_plus", "photoshape_plus_pretrained", *FLOORS)
# Table 1 (synthetic pairs) and Table 2 (translated pairs): name -> model file stem (committed or variant).
TABLE1 = {
    "setting1": "material_setting1",
    "setting2": "material_setting2",
    "setting3": "material",
    "setting3_256": "material_256",  # the same Setting 3 trained and read at the 256 px frame (the 224 px backbone)
}
TABLE2 = {
    "exemplar_pair": {
        "before": "material",
        "finetuned": "material_exemplar_nolc",
        "finetuned_lc": "material_exemplar",
    },
    "projection_pair": {
        "before": "material",
        "finetuned": "material_projection_nolc",
        "finetuned_lc": "material_projection",
    },
}
ROBUSTNESS = {"mirrored": "photo_mirrored.png", "unseen_light": "photo_unseen_light.png"}


@dataclass
class PairResult:
    record: dict
    scores: dict[str, dict] = field(default_factory=dict)  # method -> part scores
    image_l2: dict[str, float] = field(default_factory=dict)
    renders: dict[str, np.ndarray] = field(default_factory=dict)  # method / "truth" -> (S, S, 3)
    table1: dict[str, dict] = field(default_factory=dict)
    table2: dict[str, dict[str, dict]] = field(default_factory=dict)
    robustness: dict[str, dict] = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    panels: dict[str, np.ndarray] = field(default_factory=dict)  # gallery images
    mask: np.ndarray | None = None


class Evaluator:
    def __init__(self, models_dir, variants: dict[str, Path], image_size: int = 128) -> None:
        self.pipeline = TransferPipeline(models_dir=models_dir)
        self.pipeline.load_models()
        self.library = self.pipeline.library
        self.D = self.library.distances()
        cats = sorted({s.category for s in self.library.specs})
        self.material_category = np.array([cats.index(s.category) for s in self.library.specs])
        self.models_dir = models_dir
        self.variants = variants
        self.image_size = image_size
        self.renderer = ShapeRenderer(image_size, self.library)
        self._models: dict[str, object] = {}
        self.floors = Floors(self.model("material"))

    def model(self, stem: str):
        """A committed model or an exported variant; None when the variant is not available."""
        if stem not in self._models:
            if stem in self.variants:
                self._models[stem] = load_model(stem, self.variants[stem].parent)
            else:
                try:
                    self._models[stem] = load_model(stem, self.models_dir)
                except ModelError:  # a variant or baseline model that was not exported
                    self._models[stem] = None
        return self._models[stem]

    def close(self) -> None:
        self.renderer.close()
        self.pipeline.close()

    # -- helpers
    def _score(self, assigned, truth) -> dict:
        return part_scores(assigned, truth, self.D, self.material_category)

    def _predict_ids(
        self, stem: str, rgb, mask, region_masks, category: str, labels: list[str], photo=None
    ) -> list[int] | None:
        """``photo``: the framed photo ``rgb`` is, so a head with its own frame reads the photo's pixels there."""
        model = self.model(stem)
        if model is None:
            return None
        probs = predict_regions(model, rgb, mask, region_masks, category=category, labels=labels, photo=photo)
        return [int(p.argmax()) for p in probs]

    def _render(self, shape, materials: list[int], camera, rig, tints=None) -> tuple[np.ndarray, np.ndarray]:
        vocab = vocabulary(shape.category)
        tints = tints or [None] * len(materials)
        self.renderer.set_shape(
            [
                RenderPart(p.name, vocab.id_of(p.label), p.mesh, m, t)
                for p, m, t in zip(shape.parts, materials, tints)
            ]
        )
        rgba, _ = self.renderer.render_color(camera, rig)
        return over_white(rgba), rgba[..., 3] > 0

    # -- one pair
    def evaluate_pair(self, pair_dir: Path, record: dict, robustness: bool) -> PairResult:
        result = PairResult(record)
        category = record["category"]
        options = TransferOptions(category=category, previews=False)
        photo = (pair_dir / "photo.png").read_bytes()
        shape_bytes = (pair_dir / "shape.glb").read_bytes()
        inference = self.pipeline.infer(
            photo, shape_bytes, options, photo_name="photo.png", shape_name="shape.glb"
        )
        shape = inference.shape
        target = record["target"]["parts"]
        if [p.name for p in shape.parts] != [p["name"] for p in target]:
            raise RuntimeError(f"{pair_dir}: the GLB's parts are not the record's")
        truth_all = [p["material_id"] for p in target]
        truth = [p["material_id"] if p["source"] == "label" else None for p in target]
        ours = [a.material_id for a in inference.assignments]
        assigned = {"ours": ours, "ours_library_colours": ours}
        tints = {"ours": [t[0] for t in self.pipeline.colour_tints(inference, [[m] for m in ours])]}
        regions = inference.regions
        for floor in FLOORS:
            probs = [
                self.floors.probs(floor, inference.prepared.rgb, regions.exemplar_masks),
                self.floors.probs(floor, inference.translation.color, regions.projection_masks),
            ]
            photo = self.floors.probs(floor, inference.prepared.rgb, regions.photo_masks)
            assigned[floor] = [
                a.material_id for a in assign_from(shape, regions, *probs, top_k=1, photo_probs=photo)
            ]
        alignment = align(self.pipeline, inference)
        assigned["photoshape"] = photoshape(inference, alignment)
        seg_model = self.model(f"segmentation_{category}")
        segmentation = None
        if seg_model is not None:
            segmentation = unet_segmentation(seg_model, inference)
            assigned["photoshape_plus"] = photoshape_plus(self.pipeline, inference, segmentation, alignment)
        ours_segmenter = self.model(segmentation_model_name(category))
        if ours_segmenter is not None:
            pretrained = pretrained_segmentation(self.pipeline, ours_segmenter, inference)
            assigned["photoshape_plus_pretrained"] = photoshape_plus(self.pipeline, inference, pretrained, alignment)
        camera, rig = camera_from(record), rig_from_json(record["light_rig"])
        result.renders["truth"], result.mask = self._render(shape, truth_all, camera, rig)
        for method, ids in assigned.items():
            result.scores[method] = self._score(ids, truth)
            result.renders[method], _ = self._render(shape, ids, camera, rig, tints.get(method))
            result.image_l2[method] = lab_distance(
                result.renders[method], result.renders["truth"], result.mask
            )

        # The exemplar's true labels and materials in the translation's frame.
        size = inference.translation.segmentation.shape[0]
        rgb, mask = resize_rgb(inference.prepared.rgb, size), resize_mask(inference.prepared.mask, size)
        vocab = vocabulary(category)
        true_labels, lookup = exemplar_truth(pair_dir, record, inference.prepared.box, size)
        material_map = lookup[true_labels]

        # Table 1: the material network on the exemplar's true part regions (the part's own material).
        present = [int(v) for v in np.unique(true_labels) if v and (true_labels == v).sum() >= MIN_REGION_PX]
        region_masks = [true_labels == v for v in present]
        region_truth = [int(lookup[v]) for v in present]
        region_labels = [vocab.path_of(v) for v in present]
        for setting, stem in TABLE1.items():
            ids = self._predict_ids(
                stem, inference.prepared.rgb, inference.prepared.mask, region_masks, category, region_labels,
                inference.prepared,
            )
            if ids is not None:
                result.table1[setting] = self._score(ids, region_truth)
        for floor in FLOORS:
            result.table1[floor] = self._score(self.floors.ids(floor, rgb, region_masks), region_truth)

        # Table 2: the two translated pairs.
        regions = material_regions(inference.segments, inference.translation.segmentation)
        ex_masks, ex_truth, ex_labels = [], [], []
        for r in regions:
            truth_r = dominant_material(material_map, r.mask, r.area)
            if truth_r is not None:  # mostly on the object: the dominant true material is the truth
                ex_masks.append(r.mask)
                ex_truth.append(truth_r)
                ex_labels.append(vocab.path_of(r.label_id))
        proj_parts = resize_mask(inference.projection.parts + 1, size, keep_values=True) - 1
        visible = [i for i in range(len(shape.parts)) if (proj_parts == i).sum() >= MIN_REGION_PX]
        pr_masks, pr_truth = [proj_parts == i for i in visible], [truth_all[i] for i in visible]
        pr_labels = [shape.parts[i].label for i in visible]
        pair_inputs = {
            "exemplar_pair": (inference.prepared.rgb, mask, ex_masks, ex_truth, ex_labels, inference.prepared),
            "projection_pair": (inference.translation.color, proj_parts >= 0, pr_masks, pr_truth, pr_labels, None),
        }
        for pair, rows in TABLE2.items():
            image, object_mask, region_masks_2, truth_2, labels_2, photo = pair_inputs[pair]
            result.table2[pair] = {}
            for row, stem in rows.items():
                ids = self._predict_ids(stem, image, object_mask, region_masks_2, category, labels_2, photo)
                if ids is not None:
                    result.table2[pair][row] = self._score(ids, truth_2)

        # Diagnostics for the failure analysis.
        seg = inference.translation.segmentation
        on_object = true_labels > 0
        true_az = record["camera"]["azimuth_deg"]
        az_error = (inference.camera.azimuth_deg - true_az + 180) % 360 - 180
        result.diagnostics = {
            "azimuth_error_deg": round(float(az_error), 1),
            "mirrored": bool(abs(inference.camera.azimuth_deg + true_az) + 15 < abs(az_error)),
            "translated_seg_accuracy": round(float((seg[on_object] == true_labels[on_object]).mean()), 3)
            if on_object.any()
            else None,
            "matched_parts": sum(t is not None for t in truth),
            "parts": len(truth),
        }
        if segmentation is not None:
            result.diagnostics["photoshape_plus_seg_accuracy"] = round(
                float((segmentation[on_object] == true_labels[on_object]).mean()), 3
            )
        result.panels = {
            "exemplar": rgb,
            "projection": inference.projection.labels,
            "translated_seg": seg,
            "translated_color": inference.translation.color,
        }

        if robustness:
            for variant, name in ROBUSTNESS.items():
                inf = self.pipeline.infer((pair_dir / name).read_bytes(), shape_bytes, options)
                result.robustness[variant] = self._score([a.material_id for a in inf.assignments], truth)
            result.robustness["original"] = result.scores["ours"]
        return result


def evaluate_all(evaluator: Evaluator, data_dir: Path, records: list[dict], robustness_every: int, log=None):
    results, started = [], time.perf_counter()
    for i, record in enumerate(records):
        results.append(
            evaluator.evaluate_pair(data_dir / record["pair_id"], record, i % robustness_every == 0)
        )
        if log and (i + 1) % 10 == 0:
            log(f"[{i + 1}/{len(records)}] {time.perf_counter() - started:.0f} s")
    return results
