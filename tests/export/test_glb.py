"""The generic GLB builder: container layout, alignment, determinism, validity."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from export.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder

ROOT = Path(__file__).resolve().parents[2]


def _triangle() -> GlbBuilder:
    b = GlbBuilder()
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    n = np.tile(np.array([[0, 0, 1]], np.float32), (3, 1))
    uv = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    attrs = {
        "POSITION": b.add_accessor(v, target=ARRAY_BUFFER, bounds=True),
        "NORMAL": b.add_accessor(n, target=ARRAY_BUFFER),
        "TEXCOORD_0": b.add_accessor(uv, target=ARRAY_BUFFER),
    }
    idx = b.add_accessor(
        np.array([0, 1, 2], np.uint16), target=ELEMENT_ARRAY_BUFFER
    )  # 6 bytes: forces padding
    png = bytes.fromhex(
        "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
        "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082"
    )
    tex = b.add_texture(b.add_image(png, "image/png"), b.add_sampler({"magFilter": 9729, "minFilter": 9729}))
    mat = b.add_material(
        {"pbrMetallicRoughness": {"baseColorTexture": {"index": tex}, "metallicFactor": 0.0}}
    )
    mesh = b.add_mesh("tri", [{"attributes": attrs, "indices": idx, "material": mat}])
    child = b.add_node("tri", mesh=mesh, extras={"part_label": "chair"}, translation=(0, 1, 0))
    b.add_scene([b.add_node("root", children=[child])])
    return b


def _chunks(data: bytes) -> tuple[dict, bytes]:
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<II", data, 12)
    assert jtype == 0x4E4F534A and jlen % 4 == 0
    js = data[20 : 20 + jlen]
    assert js.rstrip(b" ") == js.rstrip(b" \x00")  # padded with spaces
    blen, btype = struct.unpack_from("<II", data, 20 + jlen)
    assert btype == 0x004E4942 and blen % 4 == 0 and 28 + jlen + blen == len(data)
    return json.loads(js), data[28 + jlen :]


def test_layout_and_alignment():
    doc, binary = _chunks(_triangle().to_bytes())
    assert doc["asset"]["version"] == "2.0"
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0 and view["byteOffset"] + view["byteLength"] <= len(binary)
    pos = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert pos["min"] == [0, 0, 0] and pos["max"] == [1, 1, 0] and pos["componentType"] == 5126
    assert doc["bufferViews"][pos["bufferView"]]["target"] == ARRAY_BUFFER
    assert doc["accessors"][3]["componentType"] == 5123 and doc["accessors"][3]["type"] == "SCALAR"
    assert doc["nodes"][0]["extras"] == {"part_label": "chair"} and doc["nodes"][1]["children"] == [0]


def test_deterministic():
    assert _triangle().to_bytes() == _triangle().to_bytes()


def test_extensions_listed():
    b = _triangle()
    b.use_extension("KHR_materials_emissive_strength")
    doc, _ = _chunks(b.to_bytes())
    assert doc["extensionsUsed"] == ["KHR_materials_emissive_strength"] and "extensionsRequired" not in doc


def test_validator_accepts(tmp_path):
    if shutil.which("node") is None or not (ROOT / "node_modules" / "gltf-validator").exists():
        pytest.fail("node and gltf-validator are needed: run `make setup` (npm ci)")
    path = tmp_path / "tri.glb"
    path.write_bytes(_triangle().to_bytes())
    out = subprocess.run(
        ["node", "tools/validate_gltf.mjs", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    report = json.loads(out.stdout)
    assert out.returncode == 0 and report["numErrors"] == 0 and report["numWarnings"] == 0, report
