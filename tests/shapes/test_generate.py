"""Every family generates plausible, correctly labelled, closed shapes with metric UVs."""

from __future__ import annotations

import numpy as np
import pytest

from tmt.labels import vocabulary
from tmt.shapes import FAMILIES, generate_shape, write_glb
from tmt.shapes.primitives import (
    cached_shading_normals,
    cushion,
    fillet,
    lathe,
    rect_profile,
    ring,
    rounded_box,
    shading_normals,
    sweep,
    tube,
)
from tmt.shapes.uv import box_project_uv

CASES = [(cat, fam) for cat, fams in FAMILIES.items() for fam in fams]
# (min, max) of the overall size per axis in metres: x, y (height), z
SIZES = {
    "chair": ((0.3, 1.0), (0.5, 1.4), (0.3, 1.0)),
    "table": ((0.5, 2.4), (0.6, 1.1), (0.4, 2.4)),
    "bed": ((0.9, 2.2), (0.5, 2.5), (1.8, 2.4)),
}


def test_family_counts():
    assert len(FAMILIES["chair"]) >= 10 and len(FAMILIES["table"]) >= 6 and len(FAMILIES["bed"]) >= 4


@pytest.mark.parametrize("category,family", CASES)
def test_family_shape(category, family):
    shape = generate_shape(category, 11, family)
    assert shape.category == category and shape.family == family
    leaves = set(vocabulary(category).leaves)
    assert {p.label for p in shape.parts} <= leaves
    assert len({p.name for p in shape.parts}) == len(shape.parts)
    lo, hi = shape.bounds()
    assert abs(lo[1]) < 1e-9  # on the floor
    assert np.allclose([(lo[0] + hi[0]) / 2, (lo[2] + hi[2]) / 2], 0, atol=1e-9)
    for axis, (a, b) in enumerate(SIZES[category]):
        assert a <= hi[axis] - lo[axis] <= b, (axis, hi - lo)
    assert 500 <= shape.face_count() <= 20_000
    for part in shape.parts:
        mesh = part.mesh
        assert mesh.volume > 0, part.name
        welded = mesh.copy()
        welded.merge_vertices(merge_tex=True, merge_norm=True)
        assert welded.is_watertight and welded.is_winding_consistent, part.name
        uv = mesh.visual.uv
        assert uv.shape == (len(mesh.vertices), 2) and np.isfinite(uv).all()
        # metric: the UV extent is on the scale of the part itself (metres), not normalised to [0, 1]
        assert np.ptp(uv, axis=0).max() <= 4 * np.ptp(mesh.vertices, axis=0).max() + 1e-6


def test_families_share_leg_labels_with_distinct_names():
    shape = generate_shape("table", 3, "four_leg")
    legs = [p for p in shape.parts if p.label.endswith("/leg")]
    assert len(legs) == 4 and len({p.label for p in legs}) == 1 and len({p.name for p in legs}) == 4


def test_special_parts_present():
    labels = {
        f: {p.label.rsplit("/", 1)[1] for p in generate_shape(c, 5, f).parts}
        for c, f in [
            ("chair", "swivel"),
            ("bed", "bunk_with_ladder"),
            ("chair", "rocking"),
            ("bed", "four_poster"),
            ("table", "drawers"),
        ]
    }
    assert {"wheel", "caster_stem", "central_support", "lever", "knob"} <= labels["swivel"]
    assert {"ladder_vertical_bar", "rung", "mattress", "pillow"} <= labels["bunk_with_ladder"]
    assert "rocker" in labels["rocking"] and "bed_post" in labels["four_poster"]
    assert {"drawer_front", "handle", "vertical_side_panel"} <= labels["drawers"]
    bunk = generate_shape("bed", 5, "bunk_with_ladder")
    assert sum(p.label.endswith("/mattress") for p in bunk.parts) == 2


def test_deterministic_and_varied():
    a = write_glb(generate_shape("chair", 42), None)
    b = write_glb(generate_shape("chair", 42), None)
    assert a == b
    x, y = generate_shape("chair", 1, "four_leg"), generate_shape("chair", 2, "four_leg")
    assert not np.allclose(x.bounds(), y.bounds())
    fams = {generate_shape("chair", s).family for s in range(30)}
    assert len(fams) >= 5


def test_unknown_family_or_category():
    with pytest.raises(ValueError):
        generate_shape("sofa", 0)
    with pytest.raises(ValueError):
        generate_shape("chair", 0, "nope")


@pytest.mark.parametrize(
    "mesh",
    [
        rounded_box((0.4, 0.2, 0.1), 0.03),
        rounded_box((1, 1, 1)),
        cushion((0.5, 0.1, 0.5), 0.04, 0.03),
        lathe([(0, 0), (0.1, 0), (0.05, 0.3), (0, 0.3)]),
        ring(0.2, 0.01),
        sweep(
            fillet([[0, 0, 0], [0, 0.5, 0], [0, 0.5, 0.4]], 0.1),
            rect_profile(0.02, 0.05, 0.005),
            up=(1, 0, 0),
        ),
        tube([[0, 0, 0], [0.3, 0, 0]], 0.02),
    ],
    ids=["rbox", "box", "cushion", "lathe", "ring", "sweep", "tube"],
)
def test_primitives_closed_outward(mesh):
    assert mesh.volume > 0
    welded = mesh.copy()
    welded.merge_vertices(merge_tex=True, merge_norm=True)
    assert welded.is_watertight and welded.is_winding_consistent


def test_box_volume_and_uv():
    box = rounded_box((0.5, 0.2, 0.1))
    assert np.isclose(box.volume, 0.5 * 0.2 * 0.1)
    proj = box_project_uv(box)
    assert len(proj.faces) == len(box.faces)
    # metres: u spans the 0.5 m length, v at most the 0.2 m height (sides keep +Y as v)
    assert np.allclose(np.ptp(proj.visual.uv, axis=0), [0.5, 0.2])


def test_shading_normals_are_kept_while_the_mesh_is_unchanged():
    """A job renders the same parts several times; their normals are computed once, and again when the mesh moves."""
    mesh = rounded_box((0.5, 0.2, 0.1))
    first = cached_shading_normals(mesh)
    np.testing.assert_array_equal(first, shading_normals(mesh))
    first[:] = 0  # a caller's copy: the kept normals are not touched
    np.testing.assert_array_equal(cached_shading_normals(mesh), shading_normals(mesh))
    mesh.vertices = mesh.vertices @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # turned 90 degrees
    np.testing.assert_allclose(cached_shading_normals(mesh), shading_normals(mesh))
