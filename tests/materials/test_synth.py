"""Synthesis: dtype/shape, determinism, decodable normals, and tileability of every category."""

import numpy as np
import pytest

from tmt.materials.spec import CATEGORIES, load_spec
from tmt.materials.synth import synthesize

SPECS = load_spec()
# One material of every family of every category.
SAMPLE = list({(s.category, s.family): s for s in reversed(SPECS)}.values())


def _boundary_diffs(a: np.ndarray, axis: int) -> tuple[float, np.ndarray]:
    """Mean |difference| across each interior column (row) boundary, and across the wrap."""
    a = a.astype(np.float32)
    interior = np.abs(np.diff(a, axis=axis)).mean(axis=tuple(i for i in range(a.ndim) if i != axis))
    first = np.take(a, 0, axis=axis)
    last = np.take(a, -1, axis=axis)
    return float(np.abs(first - last).mean()), interior


def _seam_ok(a: np.ndarray, axis: int) -> bool:
    """The wrap boundary is no outlier among the interior ones (10 % + half a uint8 step of slack)."""
    wrap, interior = _boundary_diffs(a, axis)
    return wrap <= 1.1 * interior.max() + 0.5


def _wrap_rank(a: np.ndarray, axis: int) -> float:
    """Fraction of interior boundaries with a smaller difference than the wrap (0.5 expected)."""
    wrap, interior = _boundary_diffs(a, axis)
    return float((interior < wrap).mean() + 0.5 * (interior == wrap).mean())


def test_sample_covers_every_category():
    assert {s.category for s in SAMPLE} == set(CATEGORIES)
    assert len(SAMPLE) >= 20


@pytest.mark.parametrize("spec", SAMPLE, ids=lambda s: s.name)
def test_maps_tile_without_seams(spec):
    maps = synthesize(spec, 96)
    for name in ("base_color", "metallic_roughness", "normal"):
        a = getattr(maps, name)
        assert _seam_ok(a, axis=1), (name, "columns")
        assert _seam_ok(a, axis=0), (name, "rows")


def test_wrap_boundaries_are_typical_on_average():
    # If maps tiled with a faint seam, the wrap would rank high among the boundaries in most
    # maps even when it stays below the interior maximum; exchangeable boundaries average 0.5.
    ranks = [
        _wrap_rank(getattr(synthesize(s, 96), name), axis)
        for s in SAMPLE
        for name in ("base_color", "metallic_roughness", "normal")
        for axis in (0, 1)
    ]
    assert np.mean(ranks) < 0.65
    assert np.mean(np.array(ranks) > 0.95) < 0.15


def test_seam_check_detects_a_seam():
    # Control: a crop of a tileable map is not tileable; both statistics must notice.
    spec = next(s for s in SPECS if s.family == "flatsawn")
    base = synthesize(spec, 128).base_color
    assert _seam_ok(base, axis=1)
    assert not _seam_ok(base[:, :77], axis=1)
    assert _wrap_rank(base[:, :77], axis=1) == 1.0


@pytest.mark.parametrize("spec", SAMPLE[::3], ids=lambda s: s.name)
def test_deterministic_dtype_shape_normals(spec):
    a = synthesize(spec, 64)
    b = synthesize(spec, 64)
    for name in ("base_color", "metallic_roughness", "normal"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == (64, 64, 3) and x.dtype == np.uint8
        np.testing.assert_array_equal(x, y)
    assert (a.metallic_roughness[..., 0] == 255).all()
    n = a.normal.astype(np.float32) / 255 * 2 - 1
    length = np.linalg.norm(n, axis=-1)
    assert np.abs(length - 1).max() < 0.03
    assert (n[..., 2] > 0).all()


def test_category_signatures():
    by_cat = {c: [s for s in SAMPLE if s.category == c] for c in CATEGORIES}
    for s in by_cat["fabric"] + by_cat["wood"] + by_cat["leather"] + by_cat["plastic"]:
        assert synthesize(s, 32).metallic_roughness[..., 2].max() == 0, s.name
    brushed = next(s for s in SPECS if s.family == "polished")
    mr = synthesize(brushed, 32).metallic_roughness
    assert mr[..., 2].min() == 255 and mr[..., 1].mean() < 0.25 * 255
