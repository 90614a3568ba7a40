"""The object mask's training pictures: props standing on the object are drawn over it and taken out of
its mask; the shipped mix draws none."""

from __future__ import annotations

import numpy as np
import pytest

from tmt.materials.library import load_library
from training.object_mask.composites import MIXES, Cutout, make_composite
from training.object_mask.props import add_props
from training.object_mask.textures import Textures


@pytest.fixture(scope="module")
def textures():
    return Textures(load_library())


def test_props_cover_the_object_and_leave_its_mask(textures):
    rng = np.random.default_rng(4)
    covered = 0
    for _ in range(12):
        image = np.full((200, 260, 3), 128.0, np.float32)
        mask = np.zeros((200, 260), np.float32)
        mask[80:190, 40:220] = 1.0  # a sofa-like block
        before_image, before_mask = image.copy(), mask.copy()
        drawn = add_props(rng, textures, image, mask)
        assert 1 <= drawn <= 3
        dropped = (before_mask > 0.5) & (mask == 0)
        changed = np.abs(image - before_image).sum(axis=2) > 0
        # Every object pixel the props took out was drawn over; nothing outside was taken from the mask.
        assert not (dropped & ~changed).any()
        assert (mask <= before_mask).all()
        covered += int(dropped.any())
    assert covered >= 8  # they rest on the object, so nearly every draw covers some of it


def test_the_shipped_mix_draws_no_props(textures):
    rng = np.random.default_rng(5)
    body = np.full((60, 90, 3), 90, np.uint8)
    cutout = Cutout(body, np.ones((60, 90), np.float32))
    drawn = [make_composite(rng, lambda r: cutout, textures)[2] for _ in range(10)]
    assert all(d["props"] == 0 for d in drawn)
    with_props = [make_composite(rng, lambda r: cutout, textures, MIXES["rooms_props"])[2] for _ in range(20)]
    assert any(d["props"] > 0 for d in with_props)
