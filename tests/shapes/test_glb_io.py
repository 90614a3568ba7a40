"""GLB writing (validated by the Khronos glTF-Validator), round trips, and hostile input."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from export.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder
from tmt.errors import InputError
from tmt.shapes import FAMILIES, generate_shape, read_glb, write_glb
from tmt.shapes.primitives import merge, rounded_box

ROOT = Path(__file__).resolve().parents[2]


def validate(*files: Path) -> list[dict]:
    if shutil.which("node") is None or not (ROOT / "node_modules" / "gltf-validator").exists():
        pytest.fail("node and gltf-validator are needed: run `make setup` (npm ci)")
    out = subprocess.run(
        ["node", "tools/validate_gltf.mjs", *map(str, files)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(reports) == len(files), out.stderr
    return reports


def test_every_family_validates_and_round_trips(tmp_path):
    files, shapes = [], []
    for cat, fams in FAMILIES.items():
        for fam in fams:
            shape = generate_shape(cat, 3, fam)
            path = tmp_path / f"{cat}_{fam}.glb"
            write_glb(shape, path)
            files.append(path)
            shapes.append(shape)
    for report in validate(*files):
        assert report["numErrors"] == 0 and report["numWarnings"] == 0, report
    for shape, path in zip(shapes, files):
        back = read_glb(path)
        assert (back.category, back.family, back.name) == (shape.category, shape.family, shape.name)
        assert [p.name for p in back.parts] == [p.name for p in shape.parts]
        assert [p.label for p in back.parts] == [p.label for p in shape.parts]
        for a, b in zip(shape.parts, back.parts):
            assert len(a.mesh.faces) == len(b.mesh.faces)
            assert np.array_equal(a.mesh.faces, b.mesh.faces)
            assert np.allclose(a.mesh.vertices, b.mesh.vertices, atol=1e-6)
            assert np.allclose(a.mesh.visual.uv, b.mesh.visual.uv, atol=1e-5)


def test_write_returns_bytes_and_layout(tmp_path):
    shape = generate_shape("table", 0)
    data = write_glb(shape, tmp_path / "t.glb")
    assert data == (tmp_path / "t.glb").read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    root = doc["nodes"][doc["scenes"][0]["nodes"][0]]
    assert root["extras"] == {"category": "table", "family": shape.family}
    kids = [doc["nodes"][i] for i in root["children"]]
    assert [k["name"] for k in kids] == [p.name for p in shape.parts]
    assert [k["extras"]["part_label"] for k in kids] == [p.label for p in shape.parts]
    prim = doc["meshes"][0]["primitives"][0]
    assert set(prim["attributes"]) == {"POSITION", "NORMAL", "TEXCOORD_0"} and "material" in prim


# ---------------------------------------------------------------------------------------------- hostile input


def _glb(meshes, *, names=None, extras=None, uri=None, positions_hook=None) -> bytes:
    """A GLB with one node per mesh (vertices, faces)."""
    b = GlbBuilder()
    nodes = []
    for k, (v, f) in enumerate(meshes):
        v = np.asarray(v, np.float32)
        if positions_hook:
            v = positions_hook(v)
        pos = b.add_accessor(v, target=ARRAY_BUFFER, bounds=not positions_hook)
        idx = b.add_accessor(np.asarray(f, np.uint32).ravel(), target=ELEMENT_ARRAY_BUFFER)
        mesh = b.add_mesh(None, [{"attributes": {"POSITION": pos}, "indices": idx}])
        nodes.append(b.add_node(names[k] if names else None, mesh=mesh, extras=extras[k] if extras else None))
    b.add_scene(nodes)
    data = b.to_bytes()
    if uri is not None:
        data = _edit_json(data, lambda d: d["buffers"][0].__setitem__("uri", uri))
    return data


def _edit_json(data: bytes, fn) -> bytes:
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    fn(doc)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + jlen :]
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _box():
    m = rounded_box((0.2, 0.3, 0.4))
    return m.vertices, m.faces


def _write(tmp_path, data: bytes, name="x.glb") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _code(path, **kw) -> str:
    with pytest.raises(InputError) as err:
        read_glb(path, **kw)
    assert err.value.source == str(path)
    return err.value.code


def test_bad_inputs(tmp_path):
    good = _glb([_box()], names=["seat"])
    assert read_glb(_write(tmp_path, good, "good.glb"), category="chair").parts
    assert _code(tmp_path / "missing.glb") == "shape_unreadable"
    assert _code(tmp_path) == "shape_unreadable"
    assert _code(_write(tmp_path, b"", "empty.glb")) == "shape_empty"
    assert _code(_write(tmp_path, good[: len(good) // 2], "trunc.glb")) == "shape_corrupt"
    assert _code(_write(tmp_path, good[:7], "tiny.glb")) == "shape_corrupt"
    assert _code(_write(tmp_path, b"GLTF" + good[4:], "magic.glb")) == "shape_corrupt"
    assert _code(_write(tmp_path, good[:4] + struct.pack("<I", 1) + good[8:], "v1.glb")) == "shape_corrupt"
    jlen = struct.unpack_from("<I", good, 12)[0]
    bad_json = good[:20] + b"{" * 4 + good[24:]
    assert _code(_write(tmp_path, bad_json, "json.glb")) == "shape_corrupt"
    assert jlen > 0
    oob = _edit_json(good, lambda d: d["bufferViews"][0].__setitem__("byteOffset", 1 << 20))
    assert _code(_write(tmp_path, oob, "oob.glb"), category="chair") == "shape_corrupt"
    oob_acc = _edit_json(good, lambda d: d["accessors"][0].__setitem__("count", 10_000))
    assert _code(_write(tmp_path, oob_acc, "oobacc.glb"), category="chair") == "shape_corrupt"
    bad_index = _edit_json(good, lambda d: d["accessors"][1].__setitem__("bufferView", 0))
    assert _code(_write(tmp_path, bad_index, "idx.glb"), category="chair") == "shape_corrupt"
    wrong_type = _edit_json(good, lambda d: d.__setitem__("meshes", {"a": 1}))
    assert _code(_write(tmp_path, wrong_type, "type.glb"), category="chair") == "shape_corrupt"

    def nan(v):
        v = v.copy()
        v[3, 1] = np.nan
        return v

    assert (
        _code(_write(tmp_path, _glb([_box()], positions_hook=nan), "nan.glb"), category="chair")
        == "shape_non_finite"
    )
    assert _code(_write(tmp_path, good, "many.glb"), category="chair", max_faces=5) == "shape_too_many_faces"
    ext = _glb([_box()], uri="https://example.com/evil.bin")
    assert _code(_write(tmp_path, ext, "ext.glb"), category="chair") == "shape_external_uri"
    img = _edit_json(good, lambda d: d.__setitem__("images", [{"uri": "../../etc/passwd.png"}]))
    assert _code(_write(tmp_path, img, "img.glb"), category="chair") == "shape_external_uri"
    b = GlbBuilder()
    b.add_scene([b.add_node("empty")])
    assert _code(_write(tmp_path, b.to_bytes(), "nomesh.glb")) == "shape_no_parts"
    cycle = _edit_json(good, lambda d: d["nodes"][0].__setitem__("children", [0]))
    assert _code(_write(tmp_path, cycle, "cycle.glb"), category="chair") == "shape_corrupt"
    assert _code(_write(tmp_path, _glb([_box()], names=["thing"]), "nocat.glb")) == "shape_unknown_category"


def test_too_many_faces_checked_before_decoding(tmp_path):
    # the accessor claims far more indices than the buffer holds; the face limit must answer first
    huge = _edit_json(
        _glb([_box()], names=["seat"]), lambda d: d["accessors"][1].__setitem__("count", 3_000_000)
    )
    assert _code(_write(tmp_path, huge), category="chair") == "shape_too_many_faces"


# ---------------------------------------------------------------------------------------------- fallbacks


def test_labels_from_names_extras_and_root_fallback(tmp_path):
    boxes = [_box(), _box(), _box()]
    data = _glb(
        boxes,
        names=["leg_1", "Cube.004", "whatever"],
        extras=[None, None, {"part_label": "chair/chair_seat/seat_surface/seat_single_surface"}],
    )
    shape = read_glb(_write(tmp_path, data))
    assert shape.category == "chair"  # inferred from the one full label
    assert [p.label for p in shape.parts] == [
        "chair/chair_base/regular_leg_base/leg",
        "chair",
        "chair/chair_seat/seat_surface/seat_single_surface",
    ]
    assert [p.name for p in shape.parts] == ["leg_1", "Cube.004", "whatever"]
    for p in shape.parts:  # no UVs in the file: box-projected ones
        assert p.mesh.visual.uv.shape == (len(p.mesh.vertices), 2)


def test_single_unlabelled_mesh_splits_into_components(tmp_path):
    parts = [rounded_box((0.1, 0.1, 0.1), center=(x, 0.05, 0)) for x in (-0.5, 0.0, 0.5)]
    one = merge(parts)
    shape = read_glb(_write(tmp_path, _glb([(one.vertices, one.faces)], names=["Mesh"])), category="table")
    assert sorted(p.name for p in shape.parts) == ["component_0", "component_1", "component_2"]
    assert {p.label for p in shape.parts} == {"table"}
    assert sum(len(p.mesh.faces) for p in shape.parts) == len(one.faces)


def test_node_transforms_are_applied(tmp_path):
    v, f = _box()
    b = GlbBuilder()
    pos = b.add_accessor(np.asarray(v, np.float32), target=ARRAY_BUFFER, bounds=True)
    idx = b.add_accessor(np.asarray(f, np.uint32).ravel(), target=ELEMENT_ARRAY_BUFFER)
    mesh = b.add_mesh("m", [{"attributes": {"POSITION": pos}, "indices": idx}])
    child = b.add_node("leg", mesh=mesh, translation=(1, 0, 0))
    root = b.add_node("root", children=[child], scale=(2, 2, 2), extras={"category": "bed"})
    b.add_scene([root])
    shape = read_glb(_write(tmp_path, b.to_bytes()))
    assert shape.category == "bed"
    assert np.allclose(shape.parts[0].mesh.vertices, (np.asarray(v) + (1, 0, 0)) * 2, atol=1e-6)
