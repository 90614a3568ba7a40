"""Z-up GLBs (issue 14): read upright for the pipeline, written back in the file's own axes."""

from __future__ import annotations

import numpy as np
import pytest

from export.textured import write_textured_glb
from tests.conftest import validate_gltf
from tests.shapes.test_glb_compressed import (
    DATA,
    _assert_same_geometry,
    _edited,
    _materials,
    _world_positions,
)
from tmt.shapes import generate_shape, read_glb, write_glb
from tmt.shapes.up_axis import Z_UP_TO_Y_UP

REAL = sorted(DATA.glob("*.glb"))


def _z_up(doc, binary):
    """The scene under a root that turns +Y into +Z, as a Z-up exporter leaves it."""
    doc["nodes"].append({"name": "z_up", "children": doc["scenes"][0]["nodes"], "rotation": [0.5**0.5, 0, 0, 0.5**0.5]})
    doc["scenes"][0]["nodes"] = [len(doc["nodes"]) - 1]


def _nameless(doc, binary):
    for key in ("nodes", "meshes", "materials"):
        for item in doc.get(key, []):
            item.pop("name", None)
            item.pop("extras", None)


def test_z_up_file_whose_parts_are_named_is_read_upright_and_written_z_up(tmp_path, library):
    src = DATA / "GlamVelvetSofa.glb"  # parts named ..._legs, ..._feet
    upright = read_glb(src)
    shape = read_glb(_edited(src, tmp_path, _z_up, "z_up.glb"))
    assert (upright.up_source, shape.up_source) == ("file", "names")
    assert np.allclose(shape.frame, Z_UP_TO_Y_UP)
    _assert_same_geometry(upright, shape, 1e-6)  # the pipeline sees the sofa standing
    assert [p.label for p in shape.parts] == [p.label for p in upright.parts]

    out = tmp_path / "out.glb"
    data = write_textured_glb(shape, _materials(library, shape), library, out)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    to_file = np.linalg.inv(Z_UP_TO_Y_UP)[:3, :3]
    written = _world_positions(data)
    for part in upright.parts:  # the file's own axes: the sofa's height is along +Z again
        assert np.allclose(written[part.name], part.mesh.vertices @ to_file.T, atol=1e-5)
    again = read_glb(out)
    assert again.up_source == "names"
    _assert_same_geometry(upright, again, 1e-5)


def test_the_caller_can_say_up_when_the_names_cannot(tmp_path):
    src = DATA / "SheenChair.glb"
    upright = read_glb(src, category="chair")
    lying = _edited(src, tmp_path, lambda d, b: (_nameless(d, b), _z_up(d, b)), "nameless_z_up.glb")
    assert read_glb(lying, category="chair").up_source == "file"  # nothing tells: glTF's +Y is kept
    shape = read_glb(lying, category="chair", up_axis="z")
    assert shape.up_source == "caller"
    assert np.allclose(shape.bounds(), upright.bounds(), atol=1e-6)
    assert read_glb(src, category="chair", up_axis="y").up_source == "caller"
    with pytest.raises(ValueError, match="up_axis"):
        read_glb(src, category="chair", up_axis="x")


@pytest.mark.parametrize("path", REAL, ids=[p.stem for p in REAL])
def test_y_up_files_as_published_stay_as_they_are(path):
    shape = read_glb(path)
    assert shape.up_source == "file" and shape.frame is None


def test_generated_shapes_are_never_turned_the_wrong_way(tmp_path):
    """Our own files name their parts (extras.part_label). Upright files are never turned; a Z-up chair or
    table is told from its legs and top (on 100 generated shapes each: 79 % and 94 %, beds 36 %, since a
    bed's named parts are mostly neither low nor high; none of 300 upright ones was turned)."""
    told = {"chair": 0, "table": 0, "bed": 0}
    for cat in told:
        for seed in range(10):
            src = tmp_path / f"{cat}_{seed}.glb"
            write_glb(generate_shape(cat, 700 + seed), src)
            as_is = read_glb(src)
            turned = read_glb(_edited(src, tmp_path, _z_up, f"{cat}_{seed}_z.glb"))
            assert as_is.up_source == "file", (cat, seed)
            assert turned.up_source in ("names", "file"), (cat, seed)
            if turned.up_source == "names":
                told[cat] += 1
                assert np.allclose(turned.bounds(), as_is.bounds(), atol=1e-5), (cat, seed)
    assert told["chair"] + told["table"] >= 15, told
