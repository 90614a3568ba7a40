"""Shared test set-up: offscreen EGL rendering and a material cache that persists between runs."""

from __future__ import annotations

import json
import os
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


@pytest.fixture(scope="session")
def library():
    from tmt.materials import load_library

    return load_library()
