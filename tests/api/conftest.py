"""In-process API tests: the app under TestClient, a real redis-server (no worker: jobs stay queued)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.integration.conftest import stack  # noqa: F401 - the real stack, for tests/api/test_hostile.py
from tests.integration.stack import RedisServer


@pytest.fixture(scope="session")
def redis_server():
    if not shutil.which("redis-server"):
        pytest.fail("redis-server is not installed (scripts/setup-system.sh installs it)")
    server = RedisServer(Path(tempfile.mkdtemp(prefix="tmt-redis-")))
    yield server
    server.stop()
    shutil.rmtree(server.directory, ignore_errors=True)


@pytest.fixture
def settings(redis_server, tmp_path):
    from tmt.settings import Settings

    redis_server.client.flushdb()
    return Settings(
        redis_url=redis_server.url,
        storage_dir=tmp_path / "artifacts",
        api_keys={"ka": "alpha", "kb": "beta"},
        max_open_jobs=2,
        max_upload_bytes=500_000,
    )


@pytest.fixture
def client(settings):
    from api.main import create_app

    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        c.headers["Authorization"] = "Bearer ka"
        yield c
