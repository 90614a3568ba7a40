"""The learned object mask (services.object_mask, models/object_mask.onnx) on real rooms and drawn ones.

A user's photo of a sofa in a living room must come out as one sofa, not as the fragments whose
colours differ from the rug; a product shot on a backdrop must stay as exact as the colour
separation made it.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from services.models import MODELS_DIR, load_model
from services.object_mask import letterbox, objectness, unletterbox
from services.photo import load_photo, separate_object, separate_object_with_source
from services.segment import separate_background

REAL = Path(__file__).resolve().parents[1] / "data" / "real"
BOXES = json.loads((REAL / "object_boxes.json").read_text())["boxes"]


@pytest.fixture(scope="module")
def object_probability():
    return objectness(load_model("material_backbone", MODELS_DIR, threads=2), load_model("object_mask", MODELS_DIR, threads=2))


def _box_iou(mask: np.ndarray, box) -> float:
    ys, xs = np.nonzero(mask)
    if not len(ys):
        return 0.0
    a = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    inter = max(0, min(a[2], box[2]) - max(a[0], box[0])) * max(0, min(a[3], box[3]) - max(a[1], box[1]))
    area = lambda b: (b[2] - b[0]) * (b[3] - b[1])
    return inter / (area(a) + area(box) - inter)


def _main_share(mask: np.ndarray) -> float:
    """The largest connected piece's share of the mask: 1 for one object, low for fragments."""
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return float(stats[1:, cv2.CC_STAT_AREA].max() / max(mask.sum(), 1)) if count > 1 else 0.0


def test_product_shots_keep_the_colour_mask(object_probability):
    """On a studio backdrop the learned mask agrees with the colour separation, whose edges are kept."""
    for name in ("wayfair_slipper_chair_orange.jpg", "wayfair_slipper_chair_teal.jpg"):
        photo = load_photo(REAL / "photos" / name)
        mask, source = separate_object_with_source(photo, object_probability)
        assert source == "colour", name
        assert np.array_equal(mask, separate_object(photo))


def test_letterbox_round_trip():
    rgb = np.zeros((60, 200, 3), np.uint8)
    rgb[10:50, 20:180] = 200
    square, box = letterbox(rgb)
    assert square.shape == (224, 224, 3) and box[2] == 224 and (square[:box[1]] == 127).all()
    back = unletterbox((square[..., 0] > 150).astype(np.float32), box, 60, 200)
    assert back.shape == (60, 200)
    assert float(((back > 0.5) == (rgb[..., 0] > 0)).mean()) > 0.97


def test_sofas_in_rooms_come_out_whole(object_probability):
    """The nine velvet-sofa photos (rooms: rugs, pillows, tables in front): the mask is one piece
    spanning the sofa's hand-drawn box."""
    learned, colour = {}, {}
    for name, box in BOXES.items():
        photo = load_photo(REAL / name)
        mask, source = separate_object_with_source(photo, object_probability)
        assert source == "learned", name  # rooms: the two masks disagree and the learned one is used
        learned[name] = (_box_iou(mask, box), _main_share(mask))
        colour[name] = (_box_iou(separate_background(photo.rgb), box),)
    print("box IoU, main piece share (learned):", {Path(k).stem: tuple(round(v, 2) for v in s) for k, s in learned.items()})
    print("box IoU (colour separation):", {Path(k).stem: round(s[0], 2) for k, s in colour.items()})
    box_ious = [s[0] for s in learned.values()]
    # Measured (session 18, models/object_mask.onnx trained with recoloured objects): box IoU mean 0.78 (0.70-0.84;
    # session 11's mask 0.69, 0.38 where a coffee table stands in front of a grey sofa), main piece 1.0; the colour
    # separation alone 0.29.
    assert float(np.mean(box_ious)) >= 0.72, learned
    assert min(box_ious) >= 0.6, learned
    assert float(np.mean([s[1] for s in learned.values()])) >= 0.9, learned
    assert float(np.mean(box_ious)) > float(np.mean([s[0] for s in colour.values()])) + 0.3


def _encode(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, "PNG")
    return buffer.getvalue()


def test_drawn_rooms_and_backdrops(views, library, object_probability):
    """Renders made here set into drawn rooms: the learned mask
    beats the colour separation there, and on a studio backdrop it keeps the colour separation's
    exact mask."""
    from training.object_mask.composites import Cutout, Textures, make_composite

    textures = Textures(library)
    rng = np.random.default_rng(21)
    room, room_colour, studio, studio_colour = [], [], [], []
    for image, mask, _ in views:
        ys, xs = np.nonzero(mask)
        crop = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        cutout = Cutout(image[..., :3][crop], mask[crop].astype(np.float32))
        for _ in range(2):
            rgb, alpha, drawn = make_composite(rng, lambda r, c=cutout: c, textures)
            true = alpha > 0.5
            found = separate_object(load_photo(_encode(rgb), name="composite.png"), object_probability)
            iou = float((found & true).sum() / max((found | true).sum(), 1))
            classic = separate_background(rgb)
            classic_iou = float((classic & true).sum() / max((classic | true).sum(), 1))
            (studio if drawn["scene"] == "studio" else room).append(iou)
            (studio_colour if drawn["scene"] == "studio" else room_colour).append(classic_iou)
    print(f"IoU rooms: learned {np.mean(room):.3f} vs colour {np.mean(room_colour):.3f} ({len(room)}); "
          f"studio: learned {np.mean(studio):.3f} vs colour {np.mean(studio_colour):.3f} ({len(studio)})")
    # Measured (session 18, composites with recoloured objects): rooms 0.83 against 0.17 (18 pictures); studio 0.89
    # against 0.65 (6); session 11: rooms 0.81 against 0.29, studio 0.87 against 0.90: where the two disagree on a
    # backdrop the learned mask wins and is the coarser (docs/ablations.md).
    assert float(np.mean(room)) >= 0.75 and float(np.mean(room)) > float(np.mean(room_colour)) + 0.3
    assert len(studio) >= 3 and float(np.mean(studio)) >= float(np.mean(studio_colour)) - 0.08
