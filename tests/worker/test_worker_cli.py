"""``tmt worker``'s settings; its refusal to start without its models is in
``tests/integration/test_faults_models.py``."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest

from tests.integration.stack import RedisServer


@pytest.fixture(scope="module")
def redis_server():
    if not shutil.which("redis-server"):
        pytest.fail("redis-server is not installed (scripts/setup-system.sh installs it)")
    server = RedisServer(Path(tempfile.mkdtemp(prefix="tmt-redis-")))
    yield server
    server.stop()
    shutil.rmtree(server.directory, ignore_errors=True)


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
