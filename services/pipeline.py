"""Photo + segmented GLB -> PBR glTF, report and previews: the product's main job.

``TransferPipeline`` holds what is costly to create (onnxruntime sessions, the offscreen
renderer, the material library) and is made once per process: the CLI makes one, each
Celery worker process makes one after the fork.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from export.textured import PartMaterials, textured_glb
from services.assign import PartAssignment, RegionPrediction, assign_parts
from services.colour_check import part_colour_errors, render_from_photo_view
from services.colour_match import NATURAL, colour_tints
from services.exposure import categories_from_lifted, for_material_heads
from services.models import OnnxModel, load_model
from services.object_mask import OBJECT_MASK, Objectness, objectness
from services.oversegment import material_regions, superpixels
from services.photo import PreparedPhoto, load_photo, prepare_photo, separate_object_with_source
from services.photo_alignment import align_parts
from services.photo_segmentation import (
    label_segments,
    segment_maps,
    segmentation_model_name,
    to_shape_labels,
)
from services.pose import PoseEstimate, estimate_pose
from services.predict import backbone_maps, head_arrays, head_frame, input_size, predict_regions
from services.previews import render_previews
from services.projection import Projection, render_parts, semantic_projection
from services.silhouette_legs import with_silhouette_legs
from services.translation import Translation, translate
from tmt.errors import InputError
from tmt.labels import CATEGORIES, vocabulary
from tmt.materials.tint import Tint, mean_albedo
from tmt.render.camera import Camera
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.shapes import Shape, read_glb
from tmt.shapes.labelling.labeller import INPUT_NAME as LABELLER_INPUT
from tmt.shapes.labelling.labeller import PartLabeller
from tmt.vision.crop import resize_mask, resize_rgb
from tmt.vision.regions import BACKBONE_SIZE

Progress = Callable[[str, float], None]

# The stages in order, with the share of a typical job's time each takes (for progress bars).
STAGES = (
    ("load", 0.05),
    ("segment", 0.1),
    ("pose", 0.15),
    ("projection", 0.25),
    ("translation", 0.4),
    ("predict", 0.6),
    ("assign", 0.65),
    ("export", 0.8),
    ("previews", 1.0),
)
FRAME = 256  # working resolution of the framed photo and projection
MIN_REGION_PX = 12  # smaller regions (at the translation's size) give no prediction
# The material predictor for each pair (paper section 4.3). Photo regions (P̂_s's pieces, the regions at the
# pose, the photo's segments) read the Setting 3 head on the pretrained backbone: fine-tuned on translated
# training pairs it gained 2 Cat-acc points on Table 2's exemplar pair and lost 4.6 on real photos
# (docs/ablations.md). The projection pair (Ô_c, O_s) reads that head fine-tuned with L_c
# (training.material.translated_pairs): a point better on real photos' look-alike shapes.
EXEMPLAR_PREDICTOR = "material"
PROJECTION_PREDICTOR = "material_projection"
# The Setting 3 head at the 256 px frame votes beside the exemplar predictor (512 px frame) on every photo region,
# with this share: it reads the shared 224 px maps the segmenter needs anyway, so it costs one small MLP. The 512 px
# head reads texture, which a small or soft photo scaled up to 512 px lacks; alone it took a teal slipper chair's
# thin wooden legs for fabric (docs/ablations.md, session 21).
EXEMPLAR_COMPANION = "material_256"
COMPANION_SHARE = 0.3
MATERIAL_BACKBONE = "material_backbone"
PART_LABELLER = "part_labeller"  # labels and category of parts a file does not name (tmt.shapes.labelling)
MODEL_NAMES = tuple(
    dict.fromkeys(
        (
            "pose",
            MATERIAL_BACKBONE,
            EXEMPLAR_PREDICTOR,
            EXEMPLAR_COMPANION,
            PROJECTION_PREDICTOR,
            PART_LABELLER,
            OBJECT_MASK,
            *(f"translation_{c}" for c in CATEGORIES),
            *(segmentation_model_name(c) for c in CATEGORIES),
        )
    )
)


@dataclass
class TransferOptions:
    category: str | None = None
    up_axis: str = "auto"  # "y", "z", or "auto": told from the part names (tmt.shapes.up_axis)
    seed: int = 0
    previews: bool = True
    preview_size: int = 256
    max_faces: int = 500_000
    max_pixels: int = 40_000_000
    top_k: int = 3
    match_colour: bool = True  # tint each chosen material to the photo's colour (services.colour_match)


@dataclass
class TransferResult:
    glb: bytes
    report: dict
    previews: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class Inference:
    """What the stages before export produce (``TransferPipeline.infer``)."""

    shape: Shape
    prepared: PreparedPhoto  # the framed photo P_c and its mask (FRAME px)
    pose: PoseEstimate
    camera: Camera
    projection: Projection  # O_s (FRAME px)
    translation: Translation  # Ô_c and P̂_s (the translation network's size)
    regions: PairRegions  # the regions both predictions were made on (the evaluation's floors reuse them)
    assignments: list[PartAssignment]

    @property
    def segments(self) -> np.ndarray:
        """SLIC superpixels of the photo at the translation size."""
        return self.regions.segments


def _null_progress(stage: str, fraction: float) -> None:
    pass


class TransferPipeline:
    """The transfer pipeline with its models loaded.

    Parameters
    ----------
    models_dir : where the ONNX files live: ``pose``, ``translation_<category>``, and the material
        predictors named by ``EXEMPLAR_PREDICTOR`` and ``PROJECTION_PREDICTOR``.
    predictors : other (exemplar, projection) predictors: the training of the fine-tuned ones runs the
        pipeline with the head they start from.
    """

    def __init__(
        self,
        models_dir: str | Path | None = None,
        library=None,
        predictors: tuple[str, str] = (EXEMPLAR_PREDICTOR, PROJECTION_PREDICTOR),
    ) -> None:
        from tmt.materials import load_library

        self.exemplar_predictor, self.projection_predictor = predictors
        # Another exemplar predictor (the training of the fine-tuned ones) is read alone.
        self.exemplar_companion = EXEMPLAR_COMPANION if predictors[0] == EXEMPLAR_PREDICTOR else None
        defaults = {EXEMPLAR_PREDICTOR: predictors[0], PROJECTION_PREDICTOR: predictors[1]}
        names = (defaults.get(name, name) for name in MODEL_NAMES if name != EXEMPLAR_COMPANION or self.exemplar_companion)
        self.model_names = tuple(dict.fromkeys(names))

        self.library = library or load_library()
        self.models_dir = models_dir
        self._models: dict[str, OnnxModel] = {}
        self._renderers: dict[int, ShapeRenderer] = {}
        self._albedo: dict[int, np.ndarray] = {}

    def load_models(self) -> None:
        """Load every model now (a worker does this at start-up; the CLI waits until the inputs are read,
        so bad input is refused at once). ModelError names a missing or corrupt file."""
        for name in self.model_names:
            if name not in self._models:
                self._models[name] = load_model(name, self.models_dir)
        for name in self._head_backbones():
            if name not in self._models:
                self._models[name] = load_model(name, self.models_dir)

    def _head_backbones(self) -> list[str]:
        """The backbones the material heads' sidecars name (a head fine-tuned with its own top stage names its own)."""
        names = [self._backbone_name(head) for head in (self.exemplar_predictor, self.projection_predictor)]
        return [n for n in dict.fromkeys(names) if n not in self.model_names]

    def _backbone_name(self, head: str) -> str:
        return self._models[head].sidecar.get("backbone", MATERIAL_BACKBONE)

    @staticmethod
    def _reads_working_frame(head: OnnxModel) -> bool:
        """Whether a head reads the shared backbone maps of the FRAME px photo (else it frames the photo itself)."""
        return head_frame(head) in (None, FRAME) and input_size(head) == BACKBONE_SIZE

    @property
    def pose(self) -> OnnxModel:
        self.load_models()
        return self._models["pose"]

    def model(self, name: str) -> OnnxModel:
        self.load_models()
        return self._models[name]

    @property
    def translation(self) -> dict[str, OnnxModel]:
        self.load_models()
        return {c: self._models[f"translation_{c}"] for c in CATEGORIES}

    @property
    def model_hashes(self) -> dict[str, str]:
        self.load_models()
        return {name: self._models[name].sha256 for name in (*self.model_names, *self._head_backbones())}

    def renderer(self, size: int) -> ShapeRenderer:
        if size not in self._renderers:
            self._renderers[size] = ShapeRenderer(size, self.library)
        return self._renderers[size]

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def run(
        self,
        photo: str | Path | bytes,
        shape: str | Path | bytes,
        options: TransferOptions | None = None,
        *,
        photo_name: str | None = None,
        shape_name: str | None = None,
        progress: Progress | None = None,
    ) -> TransferResult:
        """Transfer the photo's materials onto the shape. Bad input raises ``InputError``."""
        options = options or TransferOptions()
        progress = progress or _null_progress
        fractions = dict(STAGES)
        timings: dict[str, float] = {}
        clock = [time.perf_counter()]

        def done(stage: str) -> None:
            now = time.perf_counter()
            timings[stage] = round((now - clock[0]) * 1000.0, 1)
            clock[0] = now
            progress(stage, fractions[stage])

        inference = self.infer(photo, shape, options, photo_name=photo_name, shape_name=shape_name, done=done)
        shape_obj, camera, assignments = inference.shape, inference.camera, inference.assignments
        projection, translation, segments = inference.projection, inference.translation, inference.segments

        ranked = [[a.material_id, *(m for m, _ in a.alternatives)] for a in assignments]
        photo_view = self.render_from_photo_view(inference, [r[0] for r in ranked])
        tints = [[None] * len(r) for r in ranked]
        if options.match_colour:
            tints = self.colour_tints(inference, ranked, photo_view)
            photo_view = self.render_from_photo_view(inference, [r[0] for r in ranked], [t[0] for t in tints])
        part_materials = [PartMaterials(r[0], r[1:], t) for r, t in zip(ranked, tints)]
        chosen_tints = [t[0] for t in tints]
        colour_errors = part_colour_errors(
            inference.prepared.rgb, inference.prepared.mask, photo_view, projection.parts, len(shape_obj.parts)
        )
        done("assign")

        glb = textured_glb(shape_obj, part_materials, self.library)
        done("export")

        previews: dict[str, np.ndarray] = {}
        if options.previews:
            parts = [
                RenderPart(rp.name, rp.label_id, rp.mesh, a.material_id, tint)
                for rp, a, tint in zip(render_parts(shape_obj), assignments, chosen_tints)
            ]
            previews = render_previews(
                self.renderer(options.preview_size),
                parts,
                camera,
                photo=inference.prepared.rgb,
                projection_labels=projection.labels,
                translated_labels=translation.segmentation,
                translated_color=translation.color,
                segments=segments,
                size=options.preview_size,
                result=photo_view if options.preview_size == FRAME else None,
            )
        done("previews")

        report = self._report(shape_obj, inference.pose, camera, assignments, tints, colour_errors, timings)
        report["photo_mask_source"] = inference.prepared.mask_source
        return TransferResult(glb=glb, report=report, previews=previews)

    def infer(
        self,
        photo: str | Path | bytes,
        shape: str | Path | bytes,
        options: TransferOptions | None = None,
        *,
        photo_name: str | None = None,
        shape_name: str | None = None,
        done: Callable[[str], None] | None = None,
    ) -> Inference:
        """Every stage up to the material assignment, with the intermediate images kept (the evaluation
        and its baselines reuse them). ``done(stage)`` is called after each stage."""
        options = options or TransferOptions()
        done = done or (lambda stage: None)
        if options.category is not None and options.category not in CATEGORIES:
            raise InputError("category", "category_unknown", f"unknown category {options.category!r}; expected one of {', '.join(CATEGORIES)}")
        photo_obj = load_photo(photo, name=photo_name, max_pixels=options.max_pixels)
        shape_obj = self._read_shape(shape, shape_name, options)
        done("load")

        mask, mask_source = separate_object_with_source(photo_obj, self.objectness)
        prepared = prepare_photo(photo_obj, mask, FRAME, mask_source)
        done("segment")

        pose = estimate_pose(self.pose, prepared.rgb, prepared.mask)
        camera = pose.camera_for(shape_obj.bounds())
        done("pose")

        projection = semantic_projection(self.renderer(FRAME), shape_obj, camera, FRAME)
        if not (projection.labels > 0).any():
            raise InputError(shape_name or "shape", "shape_not_visible", "the shape is not visible from the estimated camera")
        done("projection")

        translation = translate(self.translation[shape_obj.category], projection.labels, prepared.rgb, prepared.mask)
        legs = with_silhouette_legs(translation.segmentation, prepared.mask, shape_obj.category, [p.label for p in shape_obj.parts])
        translation = replace(translation, segmentation=legs)
        done("translation")

        assignments, regions = self._predict(shape_obj, prepared, projection, translation, options.top_k)
        done("predict")
        return Inference(shape_obj, prepared, pose, camera, projection, translation, regions, assignments)

    @property
    def objectness(self) -> Objectness:
        return objectness(self.model(MATERIAL_BACKBONE), self.model(OBJECT_MASK))

    @property
    def labeller(self) -> PartLabeller:
        model = self.model(PART_LABELLER)
        return PartLabeller(model.sidecar["classes"], lambda rows: model.run(**{LABELLER_INPUT: rows}))

    def _read_shape(self, shape, shape_name, options: TransferOptions) -> Shape:
        read = partial(
            read_glb, category=options.category, max_faces=options.max_faces, labeller=self.labeller,
            up_axis=options.up_axis,
        )
        if isinstance(shape, bytes):
            import tempfile

            with tempfile.NamedTemporaryFile(suffix=".glb") as tmp:
                tmp.write(shape)
                tmp.flush()
                try:
                    return read(tmp.name)
                except InputError as err:
                    raise InputError(shape_name or "shape", err.code, err.message) from None
        return read(shape)

    def render_from_photo_view(
        self, inference: Inference, materials: list[int], tints: list[Tint | None] | None = None
    ) -> np.ndarray:
        """The dressed shape from the photo's camera, framed like the projection (FRAME px, over white)."""
        tints = tints or [None] * len(materials)
        parts = [
            RenderPart(rp.name, rp.label_id, rp.mesh, m, t)
            for rp, m, t in zip(render_parts(inference.shape), materials, tints)
        ]
        return render_from_photo_view(self.renderer(FRAME), parts, inference.camera, inference.projection.box, FRAME)

    def colour_tints(
        self, inference: Inference, ranked: list[list[int]], untinted: np.ndarray | None = None
    ) -> list[list[Tint | None]]:
        """Per part, the tint of each ranked material that gives it the photo's colour (services.colour_match).
        ``untinted``: the result from the photo's view with the chosen materials untinted, if already rendered."""
        if untinted is None:
            untinted = self.render_from_photo_view(inference, [r[0] for r in ranked])
        labels = [p.label for p in inference.shape.parts]
        return colour_tints(
            inference.prepared.rgb, label_pixels(inference), untinted, inference.projection.parts, labels, ranked,
            self.albedo, self.gamut,
        )

    def gamut(self, material_id: int) -> np.ndarray | None:
        """The library colours (reference Lab) of a wood's or metal's category, which its tint stays near."""
        head = self.model(self.exemplar_predictor)
        category, lab = head_arrays(head)
        name = head.sidecar["categories"][category[material_id]]
        return lab[category == category[material_id]] if name in NATURAL else None

    def albedo(self, material_id: int) -> np.ndarray:
        """(3,) a library material's mean linear albedo (kept: 600 materials are 600 small arrays)."""
        if material_id not in self._albedo:
            self._albedo[material_id] = mean_albedo(self.library.maps(material_id).base_color)
        return self._albedo[material_id]

    def _predict(self, shape: Shape, prepared, projection, translation, top_k: int):
        """Predictions on both pairs and on the photo regions of the parts P̂_s lacks, then the assignment rule."""
        head = self.model(self.exemplar_predictor)
        seen, prepared = prepared, for_material_heads(prepared)  # a dark photo lifted for the heads
        maps = backbone_maps(self.model(MATERIAL_BACKBONE), prepared.rgb)  # once: the segmenter's, and the regions'
        size = translation.segmentation.shape[0]
        labels = [p.label for p in shape.parts]
        segmentation = segment_maps(self.model(segmentation_model_name(shape.category)), maps, resize_mask(prepared.mask, size))
        segmentation = to_shape_labels(segmentation, shape.category, labels)
        segmentation = with_silhouette_legs(segmentation, prepared.mask, shape.category, labels, legs_only=True)
        regions = pair_regions(shape, prepared, projection, translation, segmentation)
        photo_labels = [shape.parts[i].label for i in regions.photo_parts]
        masks = regions.exemplar_masks + regions.photo_masks + regions.segment_masks
        region_labels = regions.exemplar_labels + photo_labels + regions.segment_labels
        on_photo = self._read_photo(prepared, maps, masks, shape.category, region_labels)
        if prepared is not seen:
            # The lifted photo says which category; the photo as it is which material of it (a black leather
            # stays black: a dim light and a dark material look alike in the photo's brightness).
            seen_maps = backbone_maps(self.model(MATERIAL_BACKBONE), seen.rgb)
            on_seen = self._read_photo(seen, seen_maps, masks, shape.category, region_labels)
            on_photo = categories_from_lifted(on_photo, on_seen, head_arrays(head)[0])
        n_exemplar, n_photo = len(regions.exemplar), len(regions.photo_parts)
        projection_probs = predict_regions(
            self.model(self.projection_predictor), translation.color, regions.projection_object, regions.projection_masks,
            backbone=self.model(self._backbone_name(self.projection_predictor)), category=shape.category, labels=regions.projection_labels,
        )
        assignments = assign_from(
            shape, regions, on_photo[:n_exemplar], projection_probs, top_k,
            photo_probs=on_photo[n_exemplar : n_exemplar + n_photo], segment_probs=on_photo[n_exemplar + n_photo :],
            material_category=head_arrays(head)[0],
        )
        return assignments, regions

    def _read_photo(self, prepared, maps, masks, category: str, labels) -> np.ndarray:
        """The exemplar predictor (and its companion) on the photo regions ``masks`` of ``prepared``: one backbone
        run for the three kinds of photo region, the shared ``maps`` unless a head reads its own backbone or frame."""
        head = self.model(self.exemplar_predictor)
        backbone = self.model(self._backbone_name(self.exemplar_predictor))
        shared = backbone is self.model(MATERIAL_BACKBONE) and self._reads_working_frame(head)
        probs = predict_regions(
            head, prepared.rgb, prepared.mask, masks, backbone=backbone, category=category, labels=labels,
            maps=maps if shared else None, photo=prepared,
        )
        if self.exemplar_companion:
            companion = self.model(self.exemplar_companion)
            probs = (1.0 - COMPANION_SHARE) * probs + COMPANION_SHARE * predict_regions(
                companion, prepared.rgb, prepared.mask, masks,
                backbone=self.model(self._backbone_name(self.exemplar_companion)), category=category, labels=labels,
                maps=maps if self._reads_working_frame(companion) else None, photo=prepared,
            )
        return probs

    def _report(self, shape: Shape, pose, camera, assignments, tints, colour_errors, timings) -> dict:
        specs = self.library.specs
        in_view = [e for e in colour_errors if e is not None]
        return {
            "category": shape.category,
            "category_source": shape.category_source,
            "up_source": shape.up_source,
            # CIEDE2000 between the result from the photo's view and the photo, over the parts in view
            "colour_error_mean": round(float(np.mean(in_view)), 2) if in_view else None,
            "camera": {
                "azimuth_deg": round(camera.azimuth_deg, 3),
                "elevation_deg": round(camera.elevation_deg, 3),
                "distance": round(camera.distance, 4),
                "fov_deg": round(camera.fov_deg, 3),
                "confidence": round(pose.confidence, 4),
                "mirror_probability": round(pose.mirror_probability, 4),
            },
            "parts": [
                {
                    "name": a.name,
                    "label": a.label,
                    "label_source": part.label_source,
                    "label_confidence": round(part.label_confidence, 4),
                    "material_id": a.material_id,
                    "material_name": specs[a.material_id].name,
                    "category": specs[a.material_id].category,
                    "confidence": round(a.confidence, 4),
                    "source": a.source,
                    "colour_error": None if error is None else round(error, 2),
                    "tint": _listed(part_tints[0]),
                    **({"inherited_from": a.inherited_from} if a.inherited_from else {}),
                    "alternatives": [
                        {
                            "material_id": m, "material_name": specs[m].name, "category": specs[m].category,
                            "score": round(score, 4), "tint": _listed(tint),
                        }
                        for (m, score), tint in zip(a.alternatives, part_tints[1:])
                    ],
                }
                for a, part, part_tints, error in zip(assignments, shape.parts, tints, colour_errors)
            ],
            "timings_ms": timings,
            "models": self.model_hashes,
        }


def _listed(tint: Tint | None) -> list[float] | None:
    return None if tint is None else list(tint)


@dataclass
class PairRegions:
    """The regions both material predictions are made on (paper section 4.3), at the translation's size."""

    segments: np.ndarray  # SLIC superpixels of the photo
    photo_mask: np.ndarray
    exemplar: list  # services.oversegment.Region: superpixel pieces of P̂_s's labels on (P_c, P̂_s)
    visible: list[int]  # parts seen in the projection O_s
    projection_masks: list[np.ndarray]  # their masks on (Ô_c, O_s)
    projection_object: np.ndarray

    exemplar_labels: list[str]  # the label path of each exemplar region (from P̂_s)
    projection_labels: list[str]  # the label path of each visible part
    photo_parts: list[int] = field(default_factory=list)  # visible parts that cover the photo at the pose
    photo_masks: list[np.ndarray] = field(default_factory=list)  # their photo regions (the aligned projection)
    segment_labels: list[str] = field(default_factory=list)  # the labels the photo's own segmentation finds
    segment_masks: list[np.ndarray] = field(default_factory=list)  # and their segments

    @property
    def exemplar_masks(self) -> list[np.ndarray]:
        return [r.mask for r in self.exemplar]


def pair_regions(shape: Shape, prepared, projection, translation, segmentation: np.ndarray | None = None) -> PairRegions:
    """``segmentation``: the photo's own label map at the translation's size, in the shape's labels."""
    size = translation.segmentation.shape[0]
    photo_rgb = resize_rgb(prepared.rgb, size)
    photo_mask = resize_mask(prepared.mask, size)
    segments = superpixels(photo_rgb, photo_mask)
    regions = material_regions(segments, translation.segmentation)
    proj_parts = resize_mask(projection.parts + 1, size, keep_values=True) - 1  # (S, S) part index
    visible = [i for i in range(len(shape.parts)) if (proj_parts == i).sum() >= MIN_REGION_PX]
    vocab = vocabulary(shape.category)
    exemplar_labels = [vocab.path_of(r.label_id) for r in regions]
    # Every visible part also reads the photo where it lies at the estimated pose (the projection warped
    # onto the photo's silhouette): the only photo region of a part whose label P̂_s lacks, and a check on
    # P̂_s where it has the label but puts it on the wrong pixels.
    photo_parts, photo_masks = [], []
    if visible and photo_mask.any():
        aligned = align_parts(proj_parts, photo_mask)
        for i in visible:
            mask = aligned == i
            if mask.sum() >= MIN_REGION_PX:
                photo_parts.append(i)
                photo_masks.append(mask)
    # The photo's own segmentation, for the labels the shape has.
    segment_labels, segment_masks = [], []
    # The segmentation matches the photo to the shape by what the labels mean, so it is only as good as they are:
    # a label guessed from the geometry (a file without part names) gets no segment. P̂_s and the region at the
    # pose follow where the part lies, whatever it is called (SheenChair's wooden frame, guessed a back bar,
    # would read the photo's upholstered back).
    guessed = {p.label for p in shape.parts if p.label_source == "geometry"}
    if segmentation is not None:  # already in the shape's labels (services.photo_segmentation.to_shape_labels)
        for label_id, mask in label_segments(segmentation, MIN_REGION_PX):
            if vocab.path_of(label_id) not in guessed:
                segment_labels.append(vocab.path_of(label_id))
                segment_masks.append(mask)
    return PairRegions(
        segments,
        photo_mask,
        regions,
        visible,
        [proj_parts == i for i in visible],
        proj_parts >= 0,
        exemplar_labels,
        [shape.parts[i].label for i in visible],
        photo_parts,
        photo_masks,
        segment_labels,
        segment_masks,
    )


def label_pixels(inference: Inference) -> dict[str, np.ndarray]:
    """Label -> the framed photo's pixels of it (FRAME px), which the colour match reads: the photo
    segmentation's on the object, else P̂_s's, else, for a label both lack, its parts' photo regions at the
    estimated pose."""
    shape, mask, regions = inference.shape, inference.prepared.mask, inference.regions
    segmentation = inference.translation.segmentation
    vocab = vocabulary(shape.category)
    pixels: dict[str, np.ndarray] = {}
    for label in dict.fromkeys(p.label for p in shape.parts):
        pixels[label] = resize_mask(segmentation == vocab.id_of(label), FRAME) & mask
    # The photo's own segmentation, where it has the label: it follows the photo, P̂_s the shape's layout
    # (on synthetic pairs the result's L2-Lab to the truth falls from 10.6 to 9.0, docs/ablations.md).
    segmented: dict[str, np.ndarray] = {}
    for label, region in zip(regions.segment_labels, regions.segment_masks):
        segmented[label] = segmented.get(label, False) | (resize_mask(region, FRAME) & mask)
    for label, where in segmented.items():
        if where.sum() >= MIN_REGION_PX:
            pixels[label] = where
    lacking = {label for label, where in pixels.items() if where.sum() < MIN_REGION_PX}
    for i, region in zip(regions.photo_parts, regions.photo_masks):
        label = shape.parts[i].label
        if label in lacking:
            pixels[label] = pixels[label] | (resize_mask(region, FRAME) & mask)
    return pixels


def assign_from(
    shape: Shape, regions: PairRegions, exemplar_probs, projection_probs, top_k: int, photo_probs=None,
    material_category=None, segment_probs=None,
) -> list[PartAssignment]:
    """The assignment rule on the per-region probabilities (any predictor's: the evaluation's floors too)."""
    vocab = vocabulary(shape.category)
    exemplar_regions: dict[str, list[RegionPrediction]] = {}
    for region, probs in zip(regions.exemplar, exemplar_probs):
        exemplar_regions.setdefault(vocab.path_of(region.label_id), []).append(RegionPrediction(probs, region.area))
    projection_regions = {
        i: [RegionPrediction(probs, int(m.sum()))]
        for i, m, probs in zip(regions.visible, regions.projection_masks, projection_probs)
    }
    photo_regions = {
        i: [RegionPrediction(probs, int(m.sum()))]
        for i, m, probs in zip(regions.photo_parts, regions.photo_masks, [] if photo_probs is None else photo_probs)
    }
    segment_regions: dict[str, list[RegionPrediction]] = {}
    for label, m, probs in zip(regions.segment_labels, regions.segment_masks, [] if segment_probs is None else segment_probs):
        segment_regions.setdefault(label, []).append(RegionPrediction(probs, int(m.sum())))
    parts = [(p.name, p.label) for p in shape.parts]
    return assign_parts(
        shape.category, parts, exemplar_regions, projection_regions, top_k=top_k, photo_regions=photo_regions,
        material_category=material_category, segment_regions=segment_regions,
    )
