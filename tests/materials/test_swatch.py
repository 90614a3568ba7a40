"""The CPU-shaded swatch sphere: coverage, colour of the material, determinism."""

from __future__ import annotations

import numpy as np

from tmt.materials.swatch import render_swatch


def _first(library, category, **want):
    return next(
        s
        for s in library.specs
        if s.category == category and all(bool(getattr(s, k)) == v for k, v in want.items())
    )


def test_swatch_is_a_lit_sphere_of_the_material(library):
    spec = _first(library, "plastic", clearcoat=False)
    maps = library.maps(spec.id)
    img = render_swatch(spec, maps, 64)
    assert img.shape == (64, 64, 4) and img.dtype == np.uint8
    alpha = img[..., 3]
    assert alpha[0, 0] == alpha[0, -1] == alpha[-1, 0] == alpha[-1, -1] == 0
    assert (alpha[24:40, 24:40] == 255).all()
    assert abs((alpha / 255.0).mean() - np.pi / 4) < 0.02  # a disc, anti-aliased
    assert np.array_equal(render_swatch(spec, maps, 64), img)  # deterministic
    # Lit: brighter towards the key light (upper left) than the lower right; the hue of the base colour.
    lum = img[..., :3].astype(float).mean(axis=2)
    assert lum[16:28, 16:28].mean() > lum[36:48, 36:48].mean()
    inside = alpha == 255
    base = maps.base_color.reshape(-1, 3).mean(axis=0)
    shown = img[inside][:, :3].mean(axis=0)
    assert np.argmax(shown) == np.argmax(base), (shown, base)


def test_swatches_tell_materials_apart(library):
    ids = [_first(library, c).id for c in ("fabric", "wood", "leather", "metal", "plastic")]
    ids.append(_first(library, "leather", clearcoat=True).id)
    imgs = [render_swatch(library.specs[i], library.maps(i), 48).astype(int) for i in ids]
    for a in range(len(imgs)):
        for b in range(a + 1, len(imgs)):
            assert np.abs(imgs[a] - imgs[b]).mean() > 2.0, (ids[a], ids[b])
