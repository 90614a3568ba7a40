"""The web page test uses the same running stack as tests/integration (one worker for the session)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.integration.stack import Stack, models_dir, shared_stack


@pytest.fixture(scope="session")
def stack(request) -> Stack:
    if not shutil.which("redis-server"):
        pytest.fail("redis-server is not installed (scripts/setup-system.sh installs it)")
    if not (Path(models_dir()) / "pose.onnx").is_file():
        pytest.fail(f"no models in {models_dir()} (train them, or set TMT_MODELS_DIR=/tmp/smoke-models)")
    return shared_stack(request)
