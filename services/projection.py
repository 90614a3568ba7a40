"""The semantic projection O_s: the shape's part labels rendered from the photo's estimated pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmt.labels import vocabulary
from tmt.render.camera import Camera
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.shapes import Shape
from tmt.vision.crop import CropBox, crop_resize, object_box


@dataclass
class Projection:
    labels: np.ndarray  # (S, S) uint8 label ids, object-framed, 0 = background
    parts: np.ndarray  # (S, S) int16 part index, -1 = background
    box: CropBox  # where the frame lies in the full render


def render_parts(shape: Shape) -> list[RenderPart]:
    vocab = vocabulary(shape.category)
    return [RenderPart(p.name, vocab.id_of(p.label), p.mesh) for p in shape.parts]


def semantic_projection(renderer: ShapeRenderer, shape: Shape, camera: Camera, size: int) -> Projection:
    """Render part indices once (pixel-exact) and derive labels from them, framed like the photo."""
    parts = render_parts(shape)
    renderer.set_shape(parts)
    part_index = renderer.render_parts(camera)
    label_ids = np.array([p.label_id for p in parts], np.uint8)
    labels = np.where(part_index >= 0, label_ids[np.clip(part_index, 0, None)], 0).astype(np.uint8)
    box = object_box(part_index >= 0)
    return Projection(
        labels=crop_resize(labels, box, size, nearest=True),
        parts=crop_resize(part_index, box, size, nearest=True, fill=-1),
        box=box,
    )
