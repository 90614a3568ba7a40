"""Shared test set-up: offscreen EGL rendering and a material cache that persists between runs."""

from __future__ import annotations

import json
import os
import struct
import subprocess
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("TMT_CACHE_DIR", str(REPO / ".cache" / "tmt"))


def validate_gltf(path: Path) -> dict:
    """Run the Khronos glTF-Validator on ``path``; returns its summary for the file."""
    proc = subprocess.run(
        ["node", str(REPO / "tools" / "validate_gltf.mjs"), str(path)], capture_output=True, text=True, timeout=120, check=False
    )
    if not proc.stdout.strip():
        raise AssertionError(f"glTF-Validator produced no report: {proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def default_materials(glb: bytes) -> dict[str, str]:
    """Each mesh node's name -> the name of its first primitive's default material."""
    doc = json.loads(glb[20 : 20 + struct.unpack_from("<I", glb, 12)[0]])
    return {
        n["name"]: doc["materials"][doc["meshes"][n["mesh"]]["primitives"][0]["material"]]["name"]
        for n in doc["nodes"]
        if "mesh" in n
    }


@pytest.fixture(scope="session")
def library():
    from tmt.materials import load_library

    return load_library()
