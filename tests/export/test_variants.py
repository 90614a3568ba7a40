"""A user's material choices baked into the downloaded GLB (export/variants.py)."""

from __future__ import annotations

import pytest

from export.textured import PartMaterials, write_textured_glb
from export.variants import UnknownVariant, select_variants, variant_names
from tests.conftest import default_materials, validate_gltf
from tmt.shapes import generate_shape


def test_chosen_variants_become_the_defaults_in_order(library, tmp_path):
    shape = generate_shape("chair", seed=5)
    fabric = [s.id for s in library.specs if s.category == "fabric"][:3]
    glb = write_textured_glb(shape, [PartMaterials(fabric[0], fabric[1:]) for _ in shape.parts], library)
    names = {s: library.specs[i].name for s, i in zip(("best", "alt1", "alt2"), fabric)}
    first, second = shape.parts[0].name, shape.parts[1].name
    assert set(default_materials(glb).values()) == {names["best"]}

    # one part, then a rank for all, then the first part again: each maps only what it names
    picks = [f"{first}: {names['alt2']}", "alternative 1", f"{first}: {names['alt2']}"]
    baked = select_variants(glb, picks)
    expected = {p.name: names["alt1"] for p in shape.parts} | {first: names["alt2"]}
    assert default_materials(baked) == expected
    assert variant_names(baked) == variant_names(glb)  # still switchable
    assert select_variants(glb, [f"{second}: {names['alt1']}", "best"]) == select_variants(glb, ["best"])
    assert select_variants(glb, []) == glb
    path = tmp_path / "baked.glb"
    path.write_bytes(baked)
    report = validate_gltf(path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]

    with pytest.raises(UnknownVariant, match="no variant 'seat: gold'"):
        select_variants(glb, ["best", "seat: gold"])
    with pytest.raises(ValueError, match="more than"):
        select_variants(glb, ["best"] * 257)
