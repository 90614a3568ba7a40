"""GLBs as users have them (issue 14): Draco, meshopt, quantised, instanced and centimetre files.

The inputs are Khronos sample furniture (``tests/data/shapes/``, see its SOURCES.md); the compressed variants
are made here with ``gltf-transform`` (npm), as a user's tool chain would.
"""

from __future__ import annotations

import json
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from export.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder
from export.textured import PartMaterials, write_textured_glb
from tests.conftest import validate_gltf
from tmt.errors import InputError
from tmt.shapes import read_glb
from tmt.shapes.glb_io import check_glb
from tmt.shapes.gltf_decode import _varint as draco_varint
from tmt.shapes.primitives import rounded_box

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "shapes"
GLTF_TRANSFORM = ROOT / "node_modules" / ".bin" / "gltf-transform"
MODELS = ("SheenChair", "GlamVelvetSofa")
VARIANTS = ("draco", "meshopt", "quantize")


@pytest.fixture(scope="module")
def variants(tmp_path_factory) -> dict[tuple[str, str], Path]:
    """(model, variant) -> the model compressed by ``gltf-transform <variant>`` (defaults, as users run it)."""
    if not GLTF_TRANSFORM.exists():
        pytest.fail("gltf-transform is needed: run `make setup` (npm ci)")
    out = tmp_path_factory.mktemp("variants")
    jobs = {
        (m, v): subprocess.Popen(
            [str(GLTF_TRANSFORM), v, str(DATA / f"{m}.glb"), str(out / f"{m}_{v}.glb")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        for m in MODELS
        for v in VARIANTS
    }
    for key, job in jobs.items():
        _, err = job.communicate(timeout=120)
        assert job.returncode == 0, (key, err)
    return {key: out / f"{key[0]}_{key[1]}.glb" for key in jobs}


def _doc(data: bytes) -> tuple[dict, bytes]:
    jlen = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + jlen]), data[20 + jlen + 8 :]


def _glb(doc: dict, binary: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _edited(path: Path, tmp_path: Path, fn, name: str = "edited.glb") -> Path:
    """A copy of ``path`` with ``fn(doc, binary)`` applied (``binary`` is a bytearray)."""
    doc, binary = _doc(path.read_bytes())
    binary = bytearray(binary)
    fn(doc, binary)
    out = tmp_path / name
    out.write_bytes(_glb(doc, bytes(binary)))
    return out


def _code(path: Path) -> InputError:
    with pytest.raises(InputError) as err:
        read_glb(path, category="chair")
    return err.value


def _assert_same_geometry(a, b, tol: float) -> None:
    """Same parts (names, order, face counts) with positions and faces within ``tol`` metres."""
    assert [p.name for p in b.parts] == [p.name for p in a.parts]
    assert np.allclose(b.bounds(), a.bounds(), atol=tol)
    for pa, pb in zip(a.parts, b.parts):
        assert len(pb.mesh.faces) == len(pa.mesh.faces), pa.name
        # vertices may be reordered or split by the encoder: compare as point sets, both ways
        for x, y in ((pa.mesh.vertices, pb.mesh.vertices), (pb.mesh.vertices, pa.mesh.vertices)):
            assert cKDTree(x).query(y)[0].max() < tol, pa.name
        # and the triangles through their centroids, which a wrong connectivity would move
        ca, cb = pa.mesh.triangles_center, pb.mesh.triangles_center
        assert cKDTree(ca).query(cb)[0].max() < tol and cKDTree(cb).query(ca)[0].max() < tol, pa.name


# gltf-transform quantises positions to 14 bits by default: at most 0.14 mm off on the 2.2 m sofa
TOLERANCE = 5e-4


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("model", MODELS)
def test_compressed_variants_read_like_the_original(variants, model, variant):
    path = variants[model, variant]
    doc, _ = _doc(path.read_bytes())
    ext = {"draco": "KHR_draco_mesh_compression", "meshopt": "EXT_meshopt_compression"}.get(variant)
    assert ext is None or ext in doc["extensionsRequired"]
    if variant != "draco":  # positions really are quantised (KHR_mesh_quantization)
        assert "KHR_mesh_quantization" in doc["extensionsRequired"]
        positions = {p["attributes"]["POSITION"] for m in doc["meshes"] for p in m["primitives"]}
        assert all(doc["accessors"][i]["componentType"] != 5126 for i in positions)
    check_glb(path.read_bytes())  # the upload check accepts it
    original = read_glb(DATA / f"{model}.glb", category="chair")
    shape = read_glb(path, category="chair")
    assert shape.frame is None and len(shape.parts) == len(original.parts) >= 3
    _assert_same_geometry(original, shape, TOLERANCE)
    for pa, pb in zip(original.parts, shape.parts):  # the file's UVs are kept (quantised ones dequantised)
        a, b = (np.hstack([p.mesh.vertices, p.mesh.visual.uv]) for p in (pa, pb))
        assert max(cKDTree(a).query(b)[0].max(), cKDTree(b).query(a)[0].max()) < 2e-3, pa.name


def test_meshopt_fallback_buffer_may_hold_no_data(variants):
    doc, _ = _doc(variants["SheenChair", "meshopt"].read_bytes())
    fallback = [b for b in doc["buffers"] if b.get("extensions", {}).get("EXT_meshopt_compression")]
    assert fallback and all("uri" not in b for b in fallback)  # no data at all: valid, and read
    assert len(read_glb(variants["SheenChair", "meshopt"], category="chair").parts) == 4


def test_bad_draco_data_is_decode_failed(variants, tmp_path):
    src = variants["SheenChair", "draco"]

    def scramble(doc, binary):
        view = doc["bufferViews"][
            doc["meshes"][1]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"]
        ]
        start = view.get("byteOffset", 0)
        binary[start : start + 64] = bytes(range(64))  # the DRACO header and the start of the stream

    bad = _edited(src, tmp_path, scramble)
    check_glb(bad.read_bytes())  # the structure is fine: only decoding can tell
    err = _code(bad)
    assert err.code == "shape_decode_failed"
    assert "meshes[1].primitives[0]" in err.message and "KHR_draco_mesh_compression" in err.message

    # counts that disagree with the accessors' (which the face limit trusted) are refused too
    def recount(doc, binary):
        doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["count"] += 1

    err = _code(_edited(src, tmp_path, recount, "recount.glb"))
    assert err.code == "shape_decode_failed" and "declares" in err.message

    # a stream whose header claims more triangles than the accessor is refused at upload, before decoding
    def claim(doc, binary):
        prim = doc["meshes"][0]["primitives"][0]
        view = doc["bufferViews"][prim["extensions"]["KHR_draco_mesh_compression"]["bufferView"]]
        start = view.get("byteOffset", 0)
        assert bytes(binary[start : start + 5]) == b"DRACO" and binary[start + 8] == 1  # edgebreaker
        _, i = draco_varint(bytes(binary), start + 12)  # the vertex count; the face count follows
        _, end = draco_varint(bytes(binary), i)
        binary[i:end] = bytes([0xFF] * (end - i - 1) + [0x7F])  # the largest count of the same length

    faces = read_glb(src, category="chair").parts[0].mesh.faces
    with pytest.raises(InputError, match="states 16383 triangles") as err:
        check_glb(_edited(src, tmp_path, claim, "claim.glb").read_bytes())
    assert err.value.code == "shape_decode_failed" and f"declares {len(faces)}" in err.value.message


def test_bad_meshopt_data_is_decode_failed(variants, tmp_path):
    src = variants["SheenChair", "meshopt"]
    doc, _ = _doc(src.read_bytes())
    index = next(
        i for i, v in enumerate(doc["bufferViews"]) if "EXT_meshopt_compression" in v.get("extensions", {})
    )

    def scramble(doc, binary):
        ext = doc["bufferViews"][index]["extensions"]["EXT_meshopt_compression"]
        start = ext.get("byteOffset", 0)
        binary[start : start + ext["byteLength"]] = b"\xff" * ext["byteLength"]

    bad = _edited(src, tmp_path, scramble)
    check_glb(bad.read_bytes())
    err = _code(bad)
    assert err.code == "shape_decode_failed"
    assert f"bufferViews[{index}]" in err.message and "EXT_meshopt_compression" in err.message

    def past_end(doc, binary):
        doc["bufferViews"][index]["extensions"]["EXT_meshopt_compression"]["byteOffset"] = 1 << 30

    with pytest.raises(InputError, match="outside its buffer") as err:  # refused at upload already
        check_glb(_edited(src, tmp_path, past_end, "past_end.glb").read_bytes())
    assert err.value.code == "shape_corrupt"

    def bomb(doc, binary):  # a few compressed bytes that claim a gigabyte
        doc["bufferViews"][index]["extensions"]["EXT_meshopt_compression"]["count"] = 1 << 29

    with pytest.raises(InputError, match="MiB") as err:
        check_glb(_edited(src, tmp_path, bomb, "bomb.glb").read_bytes())
    assert err.value.code == "shape_decode_failed"


def test_required_extensions(tmp_path):
    def require(*names):
        return lambda doc, binary: doc.__setitem__("extensionsRequired", list(names))

    src = DATA / "SheenChair.glb"
    unknown = _edited(src, tmp_path, require("KHR_materials_sheen", "EXT_mesh_gpu_instancing"))
    with pytest.raises(InputError) as err:
        check_glb(unknown.read_bytes())
    assert err.value.code == "shape_unsupported" and "EXT_mesh_gpu_instancing" in err.value.message
    assert "KHR_materials_sheen" not in err.value.message
    # materials, textures and lights are dropped by the reader, so requiring them is fine
    fine = _edited(src, tmp_path, require("KHR_materials_sheen", "KHR_texture_transform"), "fine.glb")
    assert len(read_glb(fine, category="chair").parts) == 4


def test_shared_mesh_in_a_hierarchy_gives_two_parts(variants, tmp_path):
    """A Draco mesh used by a second node under a scaled, moved parent: two parts, two unique names."""
    src = variants["SheenChair", "draco"]
    metal = 2

    def instance(doc, binary):
        nodes = doc["nodes"]
        nodes.append({"name": nodes[metal]["name"], "mesh": nodes[metal]["mesh"], "translation": [0.1, 0, 0]})
        nodes.append(
            {"name": "spare", "children": [len(nodes) - 1], "translation": [1, 0, 0], "scale": [2, 2, 2]}
        )
        doc["scenes"][0]["nodes"].append(len(nodes) - 1)

    shape = read_glb(_edited(src, tmp_path, instance), category="chair")
    names = [p.name for p in shape.parts]
    assert len(names) == 5 and len(set(names)) == 5
    first, second = shape.parts[metal], shape.parts[4]
    assert second.name == f"{first.name}_1"
    assert np.allclose(second.mesh.vertices, (first.mesh.vertices + (0.1, 0, 0)) * 2 + (1, 0, 0), atol=1e-9)
    expected = np.diag([2.0, 2.0, 2.0, 1.0])
    expected[:3, 3] = (1.2, 0, 0)
    assert np.allclose(second.transform, expected)


def _world_positions(data: bytes) -> dict[str, np.ndarray]:
    """Each mesh node's POSITION data (n, 3) in world coordinates, by node name (our writer's layout)."""
    doc, binary = _doc(data)
    out = {}
    for node in doc["nodes"]:
        if "mesh" in node:
            acc = doc["accessors"][doc["meshes"][node["mesh"]]["primitives"][0]["attributes"]["POSITION"]]
            start = doc["bufferViews"][acc["bufferView"]].get("byteOffset", 0) + acc.get("byteOffset", 0)
            local = np.frombuffer(binary, np.float32, acc["count"] * 3, start).reshape(-1, 3)
            m = np.asarray(node.get("matrix", np.eye(4).ravel()), dtype=np.float64).reshape(4, 4).T
            out[node["name"]] = local @ m[:3, :3].T + m[:3, 3]
    return out


def _materials(library, shape) -> list[PartMaterials]:
    fabric = next(s.id for s in library.specs if s.category == "fabric")
    wood = next(s.id for s in library.specs if s.category == "wood")
    return [PartMaterials(fabric, [wood]) for _ in shape.parts]


@pytest.mark.parametrize("variant", ["draco", "meshopt"])
def test_output_of_a_compressed_input_validates_and_keeps_its_nodes(variants, tmp_path, library, variant):
    src = variants["SheenChair", variant]
    shape = read_glb(src, category="chair")
    out = tmp_path / "out.glb"
    data = write_textured_glb(shape, _materials(library, shape), library, out)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    # the written nodes carry the input's node matrices (meshopt's quantisation put scales on them)
    doc, _ = _doc(data)
    written = {n["name"]: n.get("matrix") for n in doc["nodes"] if "mesh" in n}
    for part in shape.parts:
        m = written[part.name]
        assert np.allclose(np.eye(4) if m is None else np.reshape(m, (4, 4)).T, part.transform)
    back = read_glb(out)
    _assert_same_geometry(shape, back, 1e-5)


def test_centimetre_file_is_read_in_metres_and_written_in_centimetres(tmp_path, library):
    src = DATA / "SheenChair.glb"

    def centimetres(doc, binary):  # the whole scene under a 100x root, as a cm export often is
        doc["nodes"].append({"name": "SheenChair", "children": doc["scenes"][0]["nodes"], "scale": [100] * 3})
        doc["scenes"][0]["nodes"] = [len(doc["nodes"]) - 1]

    cm = _edited(src, tmp_path, centimetres, "cm.glb")
    metres = read_glb(src, category="chair")
    shape = read_glb(cm, category="chair")
    assert np.allclose(shape.frame, np.diag([0.01, 0.01, 0.01, 1]))
    _assert_same_geometry(metres, shape, 1e-9)  # the pipeline sees metres

    out = tmp_path / "out.glb"
    data = write_textured_glb(shape, _materials(library, shape), library, out)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    doc, _ = _doc(data)
    for node in (n for n in doc["nodes"] if "mesh" in n):  # the file's own node matrices: 100x
        assert np.allclose(np.linalg.norm(np.reshape(node["matrix"], (4, 4))[:3, :3], axis=1), 100)
    written = _world_positions(data)
    for part in metres.parts:  # and its own coordinates: centimetres
        assert np.allclose(written[part.name], part.mesh.vertices * 100, atol=1e-3)


def test_millimetre_vertices_without_uvs(tmp_path):
    """A file in mm with no node transform and no UVs: read in metres, with metric box-projected UVs."""
    box = rounded_box((0.5, 0.8, 0.6))

    def glb(scale: float) -> Path:
        b = GlbBuilder()
        pos = b.add_accessor((box.vertices * scale).astype(np.float32), target=ARRAY_BUFFER, bounds=True)
        idx = b.add_accessor(box.faces.astype(np.uint32).ravel(), target=ELEMENT_ARRAY_BUFFER)
        b.add_scene(
            [b.add_node("seat", mesh=b.add_mesh("seat", [{"attributes": {"POSITION": pos}, "indices": idx}]))]
        )
        path = tmp_path / f"box_{scale:g}.glb"
        path.write_bytes(b.to_bytes())
        return path

    m, mm = read_glb(glb(1.0), category="chair"), read_glb(glb(1000.0), category="chair")
    assert m.frame is None and np.allclose(mm.frame, np.diag([0.001, 0.001, 0.001, 1]))
    assert np.allclose(mm.parts[0].mesh.vertices, m.parts[0].mesh.vertices, atol=1e-6)
    assert np.allclose(mm.parts[0].mesh.visual.uv, m.parts[0].mesh.visual.uv, atol=1e-5)


def _khr_meshopt_box(tmp_path: Path, filt: str = "NONE", ext: str = "KHR_meshopt_compression") -> tuple[Path, object]:
    """A one-part GLB whose positions (version 1 of the attribute codec) and triangles are meshopt views."""
    import meshopt

    box = rounded_box((0.5, 0.8, 0.6))
    verts, faces = box.vertices.astype(np.float32), box.faces.astype(np.uint32).ravel()
    pos = meshopt.encode_gltf_buffer(verts, "ATTRIBUTES", version=1)
    idx = meshopt.encode_gltf_buffer(faces, "TRIANGLES")
    pos_padded = pos + b"\0" * (-len(pos) % 4)
    views = [
        {"buffer": 1, "byteLength": verts.nbytes, "byteStride": 12, "extensions": {ext: {
            "buffer": 0, "byteLength": len(pos), "byteStride": 12, "count": len(verts), "mode": "ATTRIBUTES",
            "filter": filt}}},
        {"buffer": 1, "byteOffset": verts.nbytes, "byteLength": faces.nbytes, "extensions": {ext: {
            "buffer": 0, "byteOffset": len(pos_padded), "byteLength": len(idx), "byteStride": 4,
            "count": len(faces), "mode": "TRIANGLES"}}},
    ]
    binary = pos_padded + idx + b"\0" * (-len(idx) % 4)
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": [ext], "extensionsRequired": [ext],
        "buffers": [{"byteLength": len(binary)},
                    {"byteLength": verts.nbytes + faces.nbytes, "extensions": {ext: {"fallback": True}}}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(verts), "type": "VEC3",
             "min": verts.min(0).tolist(), "max": verts.max(0).tolist()},
            {"bufferView": 1, "componentType": 5125, "count": len(faces), "type": "SCALAR"},
        ],
        "meshes": [{"name": "seat", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"name": "seat", "mesh": 0}],
        "scenes": [{"nodes": [0]}], "scene": 0,
    }
    path = tmp_path / f"khr_meshopt_{filt}_{ext}.glb"
    path.write_bytes(_glb(doc, binary))
    return path, box


def test_khr_meshopt_compression_reads_like_ext(variants, tmp_path):
    """Khronos' KHR_meshopt_compression: the same JSON as EXT_meshopt_compression, v1 attribute data."""
    path, box = _khr_meshopt_box(tmp_path)
    check_glb(path.read_bytes())
    shape = read_glb(path, category="chair")
    assert len(shape.parts) == 1 and len(shape.parts[0].mesh.faces) == len(box.faces)
    assert np.allclose(np.sort(shape.parts[0].mesh.vertices, axis=0), np.sort(box.vertices, axis=0), atol=1e-6)

    def rename(doc, binary):  # gltf-transform's EXT file, as a KHR writer would name it
        text = json.dumps(doc).replace("EXT_meshopt_compression", "KHR_meshopt_compression")
        doc.clear()
        doc.update(json.loads(text))

    ext_file = variants["SheenChair", "meshopt"]
    khr_file = _edited(ext_file, tmp_path, rename, "khr.glb")
    _assert_same_geometry(read_glb(ext_file, category="chair"), read_glb(khr_file, category="chair"), 1e-9)

    # COLOR is KHR's filter: under the EXT name it is a malformed file, named as such
    bad, _ = _khr_meshopt_box(tmp_path, filt="COLOR", ext="EXT_meshopt_compression")
    err = _code(bad)
    assert err.code == "shape_corrupt" and "COLOR" in err.message and "EXT_meshopt_compression" in err.message
