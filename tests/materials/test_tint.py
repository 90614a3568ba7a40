"""A library material in another colour: its base colour map scaled in linear RGB."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import linear_to_srgb, srgb_to_linear
from tmt.materials.tint import MAX_GAIN, as_tint, mean_albedo, tinted_base_color


def test_a_tint_is_clamped_rounded_and_none_when_it_changes_nothing():
    assert as_tint([1.0, 1.01, 0.99]) is None
    assert as_tint([10.0, 0.01, 1.5]) == (MAX_GAIN, round(1 / MAX_GAIN, 3), 1.5)
    assert as_tint([np.nan, 1.0, 1.0]) is None and as_tint([0.0, 1.0, 1.0]) is None


def test_the_map_is_scaled_in_linear_rgb_and_keeps_its_texture():
    rng = np.random.default_rng(0)
    linear = rng.uniform(0.05, 0.2, (32, 32, 3)).astype(np.float32)
    srgb = np.rint(linear_to_srgb(linear) * 255).astype(np.uint8)
    out = tinted_base_color(srgb, (2.0, 1.0, 0.5))
    before, after = srgb_to_linear(srgb / 255.0), srgb_to_linear(out / 255.0)
    assert np.allclose(after.mean(axis=(0, 1)) / before.mean(axis=(0, 1)), (2.0, 1.0, 0.5), rtol=0.03)
    # the texture's pattern is the same: the red channel's pixels keep their order
    assert np.corrcoef(before[..., 0].ravel(), after[..., 0].ravel())[0, 1] > 0.99
    assert tinted_base_color(srgb, None) is srgb
    assert np.allclose(mean_albedo(out), after.reshape(-1, 3).mean(axis=0))
