"""Redis restarted under the service, with its append-only file on (``--appendfsync always``):

- no queued job (its record and its broker message: Celery's queue is a Redis list) and no finished job is
  lost, even when Redis is killed rather than shut down;
- while Redis is away the API answers 503 ``store_unavailable`` with ``Retry-After`` (not a 500), and the
  next request after it is back succeeds, without restarting the API;
- the worker reconnects by itself, and a job running through the restart finishes once.

They run on the shared stack (its Redis has the append-only file on) and bring back whatever they take
away, even when they fail half-way.
"""

from __future__ import annotations

import time

import httpx
import pytest

from tests.conftest import validate_gltf
from tests.integration.stack import sample_files, wait_job


@pytest.fixture
def aof_stack(stack):
    assert stack.redis.aof
    yield stack
    stack.heal()


def _assert_unavailable(response: httpx.Response) -> None:
    assert response.status_code == 503, response.text
    assert response.json()["error"]["code"] == "store_unavailable"
    assert int(response.headers["Retry-After"]) > 0


def test_redis_killed_loses_no_queued_or_finished_job(aof_stack, tmp_path):
    s = aof_stack
    with s.client("key-a") as c:
        finished = wait_job(c, c.post("/transfer", files=sample_files()).json()["id"])
        assert finished["status"] == "succeeded"
        s.stop_worker()  # so the next jobs stay queued: records and broker messages both in Redis
        queued = [c.post("/transfer", files=sample_files()).json()["id"] for _ in range(2)]
        assert s.redis.client.llen("transfer") == 2

        s.redis.stop(kill=True)  # a crash: only what is in the append-only file survives
        _assert_unavailable(c.get(f"/transfer/{finished['id']}"))
        _assert_unavailable(c.get("/transfer"))
        _assert_unavailable(c.post("/transfer", files=sample_files()))
        ready = httpx.get(f"{s.url}/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["redis"].startswith("unreachable")
        assert httpx.get(f"{s.url}/healthz").status_code == 200  # the API process itself is fine

        s.redis.start()  # same port, same directory: it replays the append-only file
        again = c.get(f"/transfer/{finished['id']}")
        assert again.status_code == 200 and again.json()["status"] == "succeeded"
        assert [c.get(f"/transfer/{j}").json()["status"] for j in queued] == ["queued"] * 2
        assert s.redis.client.llen("transfer") == 2  # the broker's messages too

        s.start_worker()
        for job_id in queued:
            done = wait_job(c, job_id, timeout=90)
            assert done["status"] == "succeeded" and done["attempts"] == 1, done
        (tmp_path / "r.glb").write_bytes(c.get(f"/transfer/{finished['id']}/result.glb").content)
        assert validate_gltf(tmp_path / "r.glb")["numErrors"] == 0


def test_worker_rides_out_a_redis_restart_mid_job(aof_stack):
    s = aof_stack
    with s.client("key-a") as c:
        job = c.post("/transfer", files=sample_files()).json()
        wait_job(c, job["id"], timeout=60, until=("running",))
        s.redis.stop()
        time.sleep(2)  # longer than a stage: the job's next record update meets no Redis
        s.redis.start()
        done = wait_job(c, job["id"], timeout=90)
        assert done["status"] == "succeeded" and done["attempts"] == 1, done  # paused, not rerun
        # The worker's broker connection came back by itself: a new job runs without a restart.
        after = wait_job(c, c.post("/transfer", files=sample_files()).json()["id"], timeout=60)
        assert after["status"] == "succeeded" and after["attempts"] == 1
        assert s.worker.poll() is None
