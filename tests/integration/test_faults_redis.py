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
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime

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


def test_redis_away_longer_than_the_worker_waits_loses_no_job(aof_stack, tmp_path):
    """Redis away for longer than a worker's patience (2 s here, 60 s by default): the running job's next
    record update fails, and the job is still not lost. Its message was never acknowledged, so it comes back
    once Redis does, and the job runs again to a whole, valid result."""
    s = aof_stack
    s.stop_worker()
    s.env["TMT_WORKER_REDIS_PATIENCE_S"] = "2"
    try:
        s.start_worker()
        with s.client("key-a") as c:
            job = c.post("/transfer", files=sample_files()).json()
            wait_job(c, job["id"], timeout=60, until=("running",))
            s.redis.stop()
            time.sleep(6)  # three times the patience
            s.redis.start()
            done = wait_job(c, job["id"], timeout=120)
            assert done["status"] == "succeeded", done
            (tmp_path / "r.glb").write_bytes(c.get(f"/transfer/{job['id']}/result.glb").content)
        assert validate_gltf(tmp_path / "r.glb")["numErrors"] == 0
        # The same worker ran it again: its main process came through the outage.
        assert s.worker.poll() is None, s.worker_log.read_text()[-3000:]
        assert "Unrecoverable error" not in s.worker_log.read_text()
    finally:
        s.env.pop("TMT_WORKER_REDIS_PATIENCE_S")
        s.stop_worker()  # the fixture's heal() starts one with the usual settings


def test_long_poll_through_a_redis_restart(aof_stack):
    """A long poll in flight when Redis dies answers 503 at once rather than hanging for its wait; once
    Redis is back, the API's event listener has reconnected by itself and a long poll is woken the moment
    the job ends."""
    s = aof_stack
    with s.client("key-a") as c:
        s.stop_worker()
        job = c.post("/transfer", files=sample_files()).json()
        with ThreadPoolExecutor(1) as pool:
            waiting = pool.submit(c.get, f"/transfer/{job['id']}", params={"wait": 25})
            time.sleep(0.5)
            s.redis.stop(kill=True)
            lost = time.monotonic()
            r = waiting.result(timeout=40)
        _assert_unavailable(r)
        assert time.monotonic() - lost < 5
        s.redis.start()
        s.start_worker()
        done = c.get(f"/transfer/{job['id']}", params={"wait": 25}, timeout=40).json()
        if done["status"] != "succeeded":  # a slow first job: one more wait
            done = c.get(f"/transfer/{job['id']}", params={"wait": 25}, timeout=40).json()
        assert done["status"] == "succeeded", done
        # Answered within a moment of the job's end: by its event, not the 5 s re-read.
        assert time.time() - datetime.fromisoformat(done["finished_at"]).timestamp() < 2.0


def test_broker_unreachable_at_submit_is_a_503_and_leaves_no_job(stack, tmp_path):
    """The job store answers but the message cannot be queued (Redis gone between the two): 503
    ``queue_unavailable``, and the record is withdrawn, so no queued job waits for a message that is not there.
    The app runs in-process here with a real producer whose broker is a closed port."""
    from fastapi.testclient import TestClient

    from api.deps import get_celery
    from api.main import create_app
    from api.queue import producer
    from tests.integration.stack import free_port
    from tmt.settings import Settings

    settings = Settings(
        redis_url=stack.redis.url, storage_dir=tmp_path / "artifacts", api_keys={"kq": "tenant-queue"}
    )
    dead = producer(settings.model_copy(update={"redis_url": f"redis://127.0.0.1:{free_port()}/0"}))
    dead.conf.broker_connection_timeout = 1
    dead.conf.task_publish_retry_policy = {"max_retries": 1, "interval_start": 0, "interval_step": 0.1}
    app = create_app(settings)
    app.dependency_overrides[get_celery] = lambda: dead
    with TestClient(app, raise_server_exceptions=False) as c:
        c.headers["Authorization"] = "Bearer kq"
        r = c.post("/transfer", files=sample_files())
        assert r.status_code == 503, r.text
        assert r.json()["error"]["code"] == "queue_unavailable" and "Retry-After" in r.headers
        assert c.get("/transfer").json()["count"] == 0  # withdrawn
    assert stack.redis.client.scard("tmt:tenant:tenant-queue:open") == 0
    assert not list((tmp_path / "artifacts").glob("tenant-queue/*"))  # and its files removed
