"""A job stopped at Celery's hard time limit is recorded as failed (job_timeout), not left running.

Celery calls the ``task_failure`` signal in the worker's main process for a hard timeout (its pool
process is killed); this runs our handler there, against a real Redis, with the job record the API
would have made.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import REPO
from tests.worker.test_worker_cli import redis_server  # noqa: F401  (the fixture)

SCRIPT = """
import json
from celery.exceptions import TimeLimitExceeded
from api.jobs import JobStore, connect
from worker.tasks import record_hard_timeout, transfer, webhook
from worker.celery_app import settings

store = JobStore(connect(settings.redis_url), settings.job_ttl_s)
running, _ = store.create("alpha", options={}, inputs={}, max_open=5)
store.start(running)
other, _ = store.create("alpha", options={}, inputs={}, max_open=5)
store.start(other)
record_hard_timeout(sender=transfer, task_id="t1", exception=TimeLimitExceeded(660), args=[running.id])
record_hard_timeout(sender=transfer, task_id="t2", exception=ValueError("not a timeout"), args=[other.id])
record_hard_timeout(sender=webhook, task_id="t3", exception=TimeLimitExceeded(660), args=[other.id])
a, b = store.get(running.id), store.get(other.id)
print(json.dumps({"a": [a.status, a.error], "b": [b.status, b.error]}))
"""


def test_hard_time_limit_fails_the_job_with_its_reason(redis_server, tmp_path):  # noqa: F811
    env = {**os.environ, "TMT_REDIS_URL": redis_server.url, "TMT_STORAGE_DIR": str(tmp_path), "PYOPENGL_PLATFORM": "egl"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=REPO, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["a"][0] == "failed" and out["a"][1]["code"] == "job_timeout" and "hard time limit" in out["a"][1]["message"]
    assert out["b"][0] == "running"  # other failures and other tasks are not this handler's business
