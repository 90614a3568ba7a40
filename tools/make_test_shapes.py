"""Make the small real test furniture under ``tests/data/shapes/`` (see its SOURCES.md).

``.venv/bin/python tools/make_test_shapes.py [MIRROR]`` reads each Khronos model's ``.gltf`` and ``.bin``
from a git copy of KhronosGroup/glTF-Sample-Assets at ``COMMIT``, drops its textures (images, textures,
samplers, every ``*Texture`` reference and the second UV set, which only the occlusion map used), packs it
as a GLB and, where it is large, simplifies it with ``gltf-transform simplify`` (npm, ``package.json``).
Node, mesh and material names, the node structure and the variants are kept as published: the part
labeller reads them. The compressed variants are made by the tests, from these files.

The Poly Haven models (``POLY_HAVEN``, CC0) are taken the same way from public repositories that mirror
them (``.gltf`` + ``.bin``, or a GLB whose meshopt geometry and WebP textures glTF-Transform decodes:
``dequantize`` reads meshopt and writes plain float attributes). Their mirrors are the bare git
directories of ``MIRRORS`` (the ``fetch`` tool's), or ``$TMT_MIRROR_<owner>_<name>``.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "data" / "shapes"
MIRROR = Path("/work/.mirror/DRx3D+glTF-Sample-Assets-OLD/repo")
COMMIT = "02d48689ce60c8799207f180ae324997e974c956"
GLTF_TRANSFORM = REPO / "node_modules" / ".bin" / "gltf-transform"
# model -> simplify ratio (None: small enough as published)
MODELS = {"SheenChair": 0.2, "GlamVelvetSofa": None}
TEXTURE_EXTENSIONS = {"KHR_texture_transform", "EXT_texture_webp"}


@dataclass(frozen=True)
class Source:
    """A model file in a public git repository: a ``.gltf`` (its ``.bin`` beside it) or a ``.glb``."""

    repo: str  # owner/name
    commit: str
    path: str
    ratio: float | None = None  # simplify ratio (None: small enough as published; all five are)


MIRRORS = {
    "RobotLocomotion/models": Path("/work/.mirror/RobotLocomotion+models/repo"),
    "nguyenxuanhuy1/game3d": Path("/work/.mirror/nguyenxuanhuy1+game3d/repo"),
}
ROBOT_LOCOMOTION = "4723170e1c8ee8bc59c342bb5c491ab8f263f1fb"
GAME3D = "ca97f3f101ab3ea465a17bd96bdef0e8cb3e7903"
RL_ASSETS, G3_MODELS = "tutorials/models/assets", "public/models"
# output name (the Poly Haven asset, https://polyhaven.com/a/<name>) -> where it is mirrored
POLY_HAVEN = {
    "sofa_03": Source("RobotLocomotion/models", ROBOT_LOCOMOTION, f"{RL_ASSETS}/sofa_03_1k.gltf"),
    "wooden_table_02": Source(
        "RobotLocomotion/models", ROBOT_LOCOMOTION, f"{RL_ASSETS}/wooden_table_02_1k.gltf"
    ),
    "painted_wooden_stool": Source(
        "RobotLocomotion/models", ROBOT_LOCOMOTION, f"{RL_ASSETS}/painted_wooden_stool_1k.gltf"
    ),
    "mid_century_lounge_chair": Source(
        "nguyenxuanhuy1/game3d", GAME3D, f"{G3_MODELS}/mid_century_lounge_chair.glb"
    ),
    "modern_coffee_table_01": Source(
        "nguyenxuanhuy1/game3d", GAME3D, f"{G3_MODELS}/modern_coffee_table_01.glb"
    ),
}


def _git_show(mirror: Path, path: str, commit: str = COMMIT) -> bytes:
    return subprocess.run(
        ["git", "-C", str(mirror), "show", f"{commit}:{path}"], capture_output=True, check=True
    ).stdout


def _mirror(repo: str) -> Path:
    return Path(os.environ.get("TMT_MIRROR_" + repo.replace("/", "_"), MIRRORS[repo]))


def _drop_textures(value):
    """``value`` without texture references (any ``*Texture`` key), recursively."""
    if isinstance(value, dict):
        return {k: _drop_textures(v) for k, v in value.items() if not k.endswith("Texture")}
    if isinstance(value, list):
        return [_drop_textures(v) for v in value]
    return value


def _untextured(doc: dict) -> dict:
    for key in ("images", "textures", "samplers"):
        doc.pop(key, None)
    doc["materials"] = _drop_textures(doc.get("materials", []))
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            prim["attributes"].pop("TEXCOORD_1", None)  # only the occlusion map read it
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in doc:
            doc[key] = [e for e in doc[key] if e not in TEXTURE_EXTENSIONS]
    return doc


def _parse_glb(data: bytes) -> tuple[dict, bytes]:
    """The JSON and BIN chunks of a GLB."""
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + json_len])
    (bin_len,) = struct.unpack_from("<I", data, 20 + json_len)
    return doc, data[28 + json_len : 28 + json_len + bin_len]


def _glb(doc: dict, binary: bytes) -> bytes:
    """A GLB container of ``doc`` (its first buffer moved into the BIN chunk; a meshopt fallback stays)."""
    doc["buffers"] = [{"byteLength": len(binary)}, *doc["buffers"][1:]]
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _gltf_transform(command: str, src: Path, dst: Path, *options: str) -> None:
    subprocess.run(
        [str(GLTF_TRANSFORM), command, str(src), str(dst), *options], check=True, capture_output=True
    )


def make(name: str, ratio: float | None, mirror: Path) -> Path:
    base = f"Models/{name}/glTF/{name}"
    doc = _untextured(json.loads(_git_show(mirror, f"{base}.gltf")))
    binary = _git_show(mirror, f"{base}.bin")
    out = OUT / f"{name}.glb"
    with tempfile.TemporaryDirectory() as tmp:
        packed = Path(tmp) / "packed.glb"
        packed.write_bytes(_glb(doc, binary))
        if ratio is not None:
            _gltf_transform("simplify", packed, packed, "--ratio", str(ratio), "--error", "0.001")
        # drops the accessors that nothing reads now; the UVs (unused without textures) and any leaf stay
        _gltf_transform("prune", packed, out, "--keep-attributes", "true", "--keep-leaves", "true")
    return out


def make_poly_haven(name: str, source: Source) -> Path:
    mirror = _mirror(source.repo)
    data = _git_show(mirror, source.path, source.commit)
    if source.path.endswith(".glb"):
        doc, binary = _parse_glb(data)
    else:
        doc = json.loads(data)
        (buffer,) = doc["buffers"]
        binary = _git_show(mirror, str(PurePosixPath(source.path).parent / buffer["uri"]), source.commit)
    out = OUT / f"{name}.glb"
    with tempfile.TemporaryDirectory() as tmp:
        packed = Path(tmp) / "packed.glb"
        # the GLB's images are in its BIN chunk; untextured, nothing reads them and glTF-Transform drops them
        packed.write_bytes(_glb(_untextured(doc), binary))
        if "EXT_meshopt_compression" in doc.get("extensionsUsed", []):
            _gltf_transform("dequantize", packed, packed)
        if source.ratio is not None:
            _gltf_transform("simplify", packed, packed, "--ratio", str(source.ratio), "--error", "0.001")
        _gltf_transform("prune", packed, out, "--keep-attributes", "true", "--keep-leaves", "true")
    left, _ = _parse_glb(out.read_bytes())
    if left.get("extensionsRequired"):
        raise RuntimeError(f"{out}: still needs {left['extensionsRequired']}")
    return out


def main() -> None:
    mirror = Path(sys.argv[1]) if len(sys.argv) > 1 else MIRROR
    OUT.mkdir(parents=True, exist_ok=True)
    paths = [make(name, ratio, mirror) for name, ratio in MODELS.items()]
    paths += [make_poly_haven(name, source) for name, source in POLY_HAVEN.items()]
    for path in paths:
        print(f"{path.relative_to(REPO)}: {path.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
