"""The photo's colour on the chosen materials: what the user sees first."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.color import rgb2lab

from services.colour_match import GAMUT_LAB, colour_tints, within_gamut
from services.pipeline import TransferOptions, TransferPipeline
from tests.conftest import REPO
from tmt.materials.noise import linear_to_srgb

PHOTOS = REPO / "tests" / "data" / "real" / "photos"
SHAPES = REPO / "tests" / "data" / "shapes"


def _srgb(linear) -> np.ndarray:
    return np.rint(linear_to_srgb(np.asarray(linear, np.float32)) * 255).astype(np.uint8)


def _lab(linear) -> np.ndarray:
    return rgb2lab(linear_to_srgb(np.asarray(linear, np.float32))[None, None].astype(np.float64))[0, 0]


def test_a_part_takes_the_photo_chromaticity_and_half_its_lightness_change():
    size = 32
    photo = np.full((size, size, 3), _srgb([0.3, 0.12, 0.05]))  # orange
    render = np.full((size, size, 3), _srgb([0.1, 0.1, 0.1]))  # the chosen material: a grey
    parts_map = np.zeros((size, size), np.int64)
    parts_map[:, size // 2:] = 1
    pixels = {"seat": np.ones((size, size), bool), "leg": np.zeros((size, size), bool)}  # P̂_s has no leg
    albedo = {7: np.array([0.2, 0.2, 0.2]), 8: np.array([0.2, 0.1, 0.1])}
    tints = colour_tints(photo, pixels, render, parts_map, ["seat", "leg"], [[7, 8], [7]], albedo.get)
    assert tints[1] == [None]  # no photo pixels of its label: the library's colour
    chosen, alternative = (np.array(t) for t in tints[0])
    tinted = 0.1 * chosen  # the render is linear in the base colour
    assert np.allclose(tinted / tinted.sum(), np.array([0.3, 0.12, 0.05]) / 0.47, atol=0.01)
    luminance = np.array([0.2126, 0.7152, 0.0722])
    assert luminance @ tinted == pytest.approx(np.sqrt((luminance @ [0.3, 0.12, 0.05]) * 0.1), rel=0.02)
    # the alternative's albedo differs: its own gain gives it the same chromaticity
    other = np.array([0.1, 0.05, 0.05]) * alternative  # its render under the same shading, tinted
    assert np.allclose(other / other.sum(), tinted / tinted.sum(), atol=0.01)


def test_a_wood_stays_near_a_library_wood():
    woods = np.array([[45.0, 12.0, 30.0], [60.0, 8.0, 25.0]])
    green = np.array([0.05, 0.3, 0.05])
    kept = within_gamut(green, woods)
    distances = np.linalg.norm(woods - _lab(kept), axis=1)
    assert distances.min() == pytest.approx(GAMUT_LAB, abs=0.5)
    brown = np.array([0.1, 0.07, 0.03])
    near = within_gamut(brown, np.vstack([woods, _lab(brown) + [3.0, 2.0, 0.0]]))  # near a wood: unchanged
    assert np.allclose(near, brown)


@pytest.fixture(scope="module")
def pipeline(library):
    p = TransferPipeline(library=library)
    yield p
    p.close()


def test_the_orange_chair_comes_back_orange(pipeline):
    """The orange velvet slipper chair on SheenChair: no library fabric is near its orange, the tinted one is."""
    photo, shape = PHOTOS / "wayfair_slipper_chair_orange.jpg", SHAPES / "SheenChair.glb"
    matched = pipeline.run(photo, shape, TransferOptions(previews=False)).report
    library = pipeline.run(photo, shape, TransferOptions(previews=False, match_colour=False)).report
    fabric = next(p for p in matched["parts"] if p["name"] == "SheenChair_fabric")
    untinted = next(p for p in library["parts"] if p["name"] == "SheenChair_fabric")
    assert fabric["material_id"] == untinted["material_id"] and untinted["tint"] is None
    assert fabric["tint"] is not None
    # each alternative in the photo's colour too (its own gain), shown so by the web page's swatches
    assert any(alt["tint"] is not None for alt in fabric["alternatives"])
    assert all(alt["tint"] is None for alt in untinted["alternatives"])
    assert fabric["colour_error"] < 8 < untinted["colour_error"]
