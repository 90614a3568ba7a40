"""``tmt worker`` refuses to start without its models, and /readyz says why."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.conftest import REPO
from tests.integration.stack import RedisServer


@pytest.fixture(scope="module")
def redis_server():
    if not shutil.which("redis-server"):
        pytest.fail("redis-server is not installed (scripts/setup-system.sh installs it)")
    server = RedisServer(Path(tempfile.mkdtemp(prefix="tmt-redis-")))
    yield server
    server.stop()
    shutil.rmtree(server.directory, ignore_errors=True)


def test_worker_refuses_to_start_without_models_and_readyz_says_why(redis_server, tmp_path):
    env = {
        **os.environ,
        "TMT_REDIS_URL": redis_server.url,
        "TMT_MODELS_DIR": str(tmp_path / "no-models"),
        "TMT_STORAGE_DIR": str(tmp_path / "artifacts"),
        "PYOPENGL_PLATFORM": "egl",
    }
    proc = subprocess.run(
        [sys.executable, "-m", "tmt.cli", "worker", "--concurrency", "1"],
        env=env,
        cwd=REPO,
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert "model error: model file" in proc.stderr and "pose.onnx is missing" in proc.stderr
    assert "refuses to start" in proc.stderr

    from api.main import create_app
    from tmt.settings import Settings

    settings = Settings(redis_url=redis_server.url, storage_dir=tmp_path / "artifacts")
    with TestClient(create_app(settings)) as client:
        r = client.get("/readyz")
    assert r.status_code == 503
    body = r.json()
    assert (
        body["status"] == "not_ready"
        and body["checks"]["redis"] == "ok"
        and body["checks"]["storage"] == "ok"
    )
    assert "no worker has its models loaded" in body["checks"]["workers"]
    assert "pose.onnx is missing" in body["checks"]["workers"]


def test_celery_config_is_json_only_and_late_acking():
    from api.queue import celery_config
    from tmt.settings import Settings

    conf = celery_config(Settings())
    assert conf["accept_content"] == ["json"] and conf["task_serializer"] == "json"
    assert conf["task_acks_late"] and conf["task_reject_on_worker_lost"]
    assert (
        conf["broker_transport_options"]["visibility_timeout"]
        > conf["task_time_limit"]
        >= conf["task_soft_time_limit"]
    )
    json.dumps(conf)  # plain data
