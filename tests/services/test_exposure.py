"""A photo too dark for the material network is lifted for its heads, and only such a photo."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from services.exposure import (
    BRIGHT_FLOOR,
    MAX_GAIN,
    categories_from_lifted,
    exposure_gain,
    for_material_heads,
)
from services.photo import load_photo, prepare_photo
from services.pipeline import FRAME
from tmt.data.assign import assign_materials
from tmt.eval.benchmark import unseen_rig
from tmt.labels import vocabulary
from tmt.materials.noise import srgb_to_linear
from tmt.render.backgrounds import composite, sample_background
from tmt.render.camera import Camera, framing_distance
from tmt.render.lights import sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.shapes import generate_shape

LUMA = np.array([0.2126, 0.7152, 0.0722])


@pytest.fixture(scope="module")
def chair_photos(library):
    """The same generated chair on white, in a studio and in the benchmark's dim unseen light: (photo, mask) each."""
    shape = generate_shape("chair", seed=41)
    rng = np.random.default_rng(41)
    mats = assign_materials("chair", [p.label for p in shape.parts], library, rng)
    vocab = vocabulary("chair")
    bounds = shape.bounds()
    radius = float(np.linalg.norm(bounds[1] - bounds[0]) / 2.0)
    camera = Camera(-30.0, 18.0, framing_distance(radius, 40.0, 0.9), 40.0, tuple(map(float, bounds.mean(axis=0))))
    _, white = sample_background(rng, 256, "studio_white")
    out = {}
    with ShapeRenderer(256, library) as renderer:
        renderer.set_shape([RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape.parts, mats)])
        for name, rig in (("studio", sample_rig(rng, "studio")), ("dim", unseen_rig())):
            rgba, _ = renderer.render_color(camera, rig)
            buf = io.BytesIO()
            Image.fromarray(composite(rgba, white)).save(buf, format="PNG")
            out[name] = (load_photo(buf.getvalue()), rgba[..., 3] > 127)
    return out


def _prepared(photo_mask):
    photo, mask = photo_mask
    return prepare_photo(photo, mask, FRAME)


def _p90(rgb, mask):
    return float(np.percentile(srgb_to_linear(rgb[mask] / 255.0) @ LUMA, 90))


def test_a_well_lit_photo_reaches_the_heads_as_it_is(chair_photos):
    prepared = _prepared(chair_photos["studio"])
    assert exposure_gain(prepared.rgb, prepared.mask) == 1.0
    assert for_material_heads(prepared) is prepared


def test_a_dim_photo_is_lifted_on_the_object_only(chair_photos):
    prepared = _prepared(chair_photos["dim"])
    gain = exposure_gain(prepared.rgb, prepared.mask)
    assert 1.2 < gain <= MAX_GAIN, gain
    lifted = for_material_heads(prepared)
    if gain < MAX_GAIN:  # lifted to the floor (8-bit rounding aside)
        assert _p90(lifted.rgb, lifted.mask) == pytest.approx(BRIGHT_FLOOR, rel=0.08)
    assert (lifted.rgb[~lifted.mask] == prepared.rgb[~prepared.mask]).all()  # the white around it stays
    assert np.array_equal(lifted.mask, prepared.mask)
    # The head's finer frame is cut from the lifted cut-out too.
    big, big_mask = lifted.framed(2 * FRAME)
    assert _p90(big, big_mask) > 1.2 * _p90(*prepared.framed(2 * FRAME))
    # A brighter object, its hue kept: the channels' ratios of the mean linear colour barely move.
    before = srgb_to_linear(prepared.rgb[prepared.mask] / 255.0).mean(axis=0)
    after = srgb_to_linear(lifted.rgb[lifted.mask] / 255.0).mean(axis=0)
    assert after.sum() > 1.2 * before.sum()
    assert np.allclose(after / after.sum(), before / before.sum(), atol=0.03)


def test_an_empty_mask_gets_no_gain():
    rgb = np.zeros((8, 8, 3), np.uint8)
    assert exposure_gain(rgb, np.zeros((8, 8), bool)) == 1.0


def test_the_lifted_reading_gives_the_category_and_the_photo_as_it_is_the_material():
    material_category = np.array([0, 0, 1, 1, 1])
    lifted = np.array([[0.1, 0.1, 0.2, 0.3, 0.3]], np.float32)  # category 1 at 0.8
    seen = np.array([[0.6, 0.2, 0.1, 0.0, 0.1]], np.float32)  # category 0 at 0.8; in 1, materials 2 and 4 alike
    out = categories_from_lifted(lifted, seen, material_category)
    assert out.sum() == pytest.approx(1.0)
    assert out[0, :2].sum() == pytest.approx(0.2) and out[0, 2:].sum() == pytest.approx(0.8)
    assert out[0, 0] == pytest.approx(0.15) and out[0, 1] == pytest.approx(0.05)  # 3 : 1, as seen
    assert out[0, 2] == pytest.approx(0.4) and out[0, 3] == pytest.approx(0.0) and out[0, 4] == pytest.approx(0.4)
