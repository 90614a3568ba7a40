"""Make the small Khronos sample furniture under ``tests/data/shapes/`` (see its SOURCES.md).

``.venv/bin/python tools/make_test_shapes.py [MIRROR]`` reads each model's ``.gltf`` and ``.bin`` from a git
copy of KhronosGroup/glTF-Sample-Assets at ``COMMIT``, drops its textures (images, textures, samplers,
every ``*Texture`` reference and the second UV set, which only the occlusion map used), packs it as a
GLB and, where it is large, simplifies it with ``gltf-transform simplify`` (npm, ``package.json``).
Node, mesh and material names, the node structure and the variants are kept as published: the part
labeller reads them. The compressed variants are made by the tests, from these files.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "data" / "shapes"
MIRROR = Path("/work/.mirror/DRx3D+glTF-Sample-Assets-OLD/repo")
COMMIT = "02d48689ce60c8799207f180ae324997e974c956"
GLTF_TRANSFORM = REPO / "node_modules" / ".bin" / "gltf-transform"
# model -> simplify ratio (None: small enough as published)
MODELS = {"SheenChair": 0.2, "GlamVelvetSofa": None}
TEXTURE_EXTENSIONS = {"KHR_texture_transform"}


def _git_show(mirror: Path, path: str) -> bytes:
    return subprocess.run(
        ["git", "-C", str(mirror), "show", f"{COMMIT}:{path}"], capture_output=True, check=True
    ).stdout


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


def _glb(doc: dict, binary: bytes) -> bytes:
    """A GLB container of ``doc`` (its one buffer moved into the BIN chunk)."""
    doc["buffers"] = [{"byteLength": len(binary)}]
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


def main() -> None:
    mirror = Path(sys.argv[1]) if len(sys.argv) > 1 else MIRROR
    OUT.mkdir(parents=True, exist_ok=True)
    for name, ratio in MODELS.items():
        path = make(name, ratio, mirror)
        print(f"{path.relative_to(REPO)}: {path.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
