"""A real service for the tests: redis-server on a free port in a temp dir, one ``tmt worker`` process
(concurrency 1) and ``tmt serve`` (uvicorn), started with the same commands the compose file runs.

One stack per test session, shared by tests/integration and tests/web (``shared_stack``), so the
machine never runs more than one worker for the tests.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import redis

REPO = Path(__file__).resolve().parents[2]
TMT = [sys.executable, "-m", "tmt.cli"]
KEYS = {"key-a": "tenant-a", "key-b": "tenant-b", "key-c": "tenant-c", "key-w": "tenant-web"}
SECRET = "test-webhook-secret"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(
    predicate, timeout: float, what: str, interval: float = 0.05, proc=None, log: Path | None = None
):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            tail = log.read_text()[-3000:] if log and log.exists() else ""
            raise RuntimeError(f"{what}: the process exited with {proc.returncode}\n{tail}")
        time.sleep(interval)
    tail = log.read_text()[-3000:] if log and log.exists() else ""
    raise TimeoutError(f"{what}: not after {timeout} s\n{tail}")


def models_dir() -> str:
    return os.environ.get("TMT_MODELS_DIR") or str(REPO / "models")


class RedisServer:
    """redis-server on loopback in ``directory``. ``aof``: the append-only file, fsynced on every write
    (``--appendonly yes --appendfsync always``), so a restart on the same port and directory loses nothing."""

    def __init__(self, directory: Path, aof: bool = False) -> None:
        self.port = free_port()
        self.directory = directory
        self.aof = aof
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.client = redis.Redis.from_url(self.url, decode_responses=True)
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        persistence = (
            ["--appendonly", "yes", "--appendfsync", "always"] if self.aof else ["--appendonly", "no"]
        )
        self.proc = subprocess.Popen(
            [
                "redis-server",
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--dir",
                str(self.directory),
                "--save",
                "",
                *persistence,
                "--logfile",
                str(self.directory / "redis.log"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

        def up():
            try:
                return self.client.ping()
            except redis.ConnectionError:
                return False
            except redis.ResponseError:  # "LOADING": still reading the append-only file
                return False

        wait_for(up, 10, "redis-server", proc=self.proc)

    def stop(self, kill: bool = False) -> None:
        """SIGTERM (a clean shutdown) or, with ``kill``, SIGKILL (a crash)."""
        if kill:
            self.proc.kill()
        else:
            self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.client.connection_pool.disconnect()


class Stack:
    """redis-server + worker + API. ``env`` holds the settings both halves get; ``settings`` overrides
    them (a dedicated stack for a fault test), ``aof`` turns on Redis's append-only file."""

    def __init__(
        self, root: Path, *, aof: bool = False, settings: dict[str, str] | None = None, worker: bool = True
    ) -> None:
        self.root = root
        self.redis = RedisServer(root, aof=aof)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "PYOPENGL_PLATFORM": "egl",
            "TMT_CACHE_DIR": os.environ.get("TMT_CACHE_DIR", str(REPO / ".cache" / "tmt")),
            "TMT_MODELS_DIR": models_dir(),
            "TMT_ORT_THREADS": "1",
            "LP_NUM_THREADS": "1",
            "TMT_ENVIRONMENT": "development",
            "TMT_REDIS_URL": self.redis.url,
            "TMT_STORAGE_DIR": str(root / "artifacts"),
            "TMT_API_KEYS": json.dumps(KEYS),
            "TMT_MAX_UPLOAD_BYTES": "2000000",
            "TMT_MAX_IMAGE_PIXELS": "4000000",
            "TMT_MAX_SHAPE_FACES": "15000",
            "TMT_MAX_OPEN_JOBS": "3",
            "TMT_WEBHOOK_SECRET": SECRET,
            "TMT_PUBLIC_URL": self.url,
            "TMT_WEBHOOK_ALLOW_PRIVATE": "true",
            "TMT_WEBHOOK_BACKOFF_S": "0.2",
            # Jobs take ~1-3 s here; a short visibility timeout lets a killed worker's job come back quickly.
            "TMT_STAGE_DELAY_S": "0.1",
            "TMT_TASK_SOFT_TIME_LIMIT_S": "9",
            "TMT_TASK_TIME_LIMIT_S": "10",
            "TMT_VISIBILITY_TIMEOUT_S": "12",
            "TMT_UNACKED_RESTORE_INTERVAL_S": "1",
            "TMT_WORKER_HEARTBEAT_S": "1",
            "TMT_TASK_MAX_RETRIES": "2",
            "TMT_TASK_RETRY_BACKOFF_S": "0.2",
            **(settings or {}),
        }
        self.env.pop("TMT_DEBUG", None)
        self.worker: subprocess.Popen | None = None
        self.workers_started = 0
        self.apis_started = 0
        self.api: subprocess.Popen | None = None
        self.start_api()
        if worker:
            self.start_worker()

    # -- the API
    def healthy(self) -> bool:
        try:
            return httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200
        except httpx.HTTPError:
            return False

    def start_api(self) -> subprocess.Popen:
        """``tmt serve`` on the stack's port (the same port after a restart, so clients keep their URL)."""
        assert self.api is None or self.api.poll() is not None, "one API at a time"
        self.apis_started += 1
        self.api_log = self.root / f"api{self.apis_started}.log"
        self.api = subprocess.Popen(
            [*TMT, "serve", "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning"],
            env=self.env,
            cwd=REPO,
            stdout=self.api_log.open("wb"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        wait_for(self.healthy, 30, "tmt serve", proc=self.api, log=self.api_log)
        return self.api

    def stop_api(self, kill: bool = False) -> None:
        if self.api is not None and self.api.poll() is None:
            os.killpg(self.api.pid, signal.SIGKILL if kill else signal.SIGTERM)
            try:
                self.api.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.api.pid, signal.SIGKILL)
                self.api.wait(5)

    # -- the worker
    def heartbeats(self) -> list[dict]:
        keys = self.redis.client.keys("tmt:worker:*")
        return [json.loads(v) for v in self.redis.client.mget(keys) if v] if keys else []

    def start_worker(self, timeout: float = 60) -> subprocess.Popen:
        assert self.worker is None or self.worker.poll() is not None, "one worker at a time"
        self.workers_started += 1
        log = self.root / f"worker{self.workers_started}.log"
        before = {h["pid"] for h in self.heartbeats()}
        self.worker = subprocess.Popen(
            [
                *TMT,
                "worker",
                "--concurrency",
                "1",
                "--loglevel",
                "INFO",
                "--hostname",
                f"w{self.workers_started}@test",
            ],
            env=self.env,
            cwd=REPO,
            stdout=log.open("wb"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.worker_log = log
        wait_for(
            lambda: {h["pid"] for h in self.heartbeats()} - before,
            timeout,
            "tmt worker",
            proc=self.worker,
            log=log,
        )
        return self.worker

    def worker_child_pid(self) -> int:
        """The pid of the pool process (the one running the jobs), from its heartbeat."""
        beats = [h for h in self.heartbeats() if h["host"]]
        return max(beats, key=lambda h: h["at"])["pid"]

    def kill_worker(self) -> None:
        """SIGKILL the whole worker, the main process and its pool, as a crash or an OOM kill would."""
        os.killpg(self.worker.pid, signal.SIGKILL)
        self.worker.wait(10)
        # A killed process leaves its heartbeat until the TTL: drop it, so readiness and pids stay true.
        for key in self.redis.client.keys("tmt:worker:*"):
            self.redis.client.delete(key)

    def stop_worker(self) -> None:
        if self.worker and self.worker.poll() is None:
            os.killpg(self.worker.pid, signal.SIGTERM)
            try:
                self.worker.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.worker.pid, signal.SIGKILL)
                self.worker.wait(5)

    def heal(self) -> None:
        """Bring back whatever a fault test took away (Redis, the API, the worker), so later tests find a
        healthy stack even when the fault test failed half-way."""
        if self.redis.proc.poll() is not None:
            self.redis.start()
        if self.api is None or self.api.poll() is not None:
            self.start_api()
        if self.worker is None or self.worker.poll() is not None:
            for key in self.redis.client.keys("tmt:worker:*"):  # a stopped worker's last beat
                self.redis.client.delete(key)
            self.start_worker()

    # -- HTTP helpers
    def client(self, key: str = "key-a") -> httpx.Client:
        return httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {key}"}, timeout=30)

    def stop(self) -> None:
        self.stop_worker()
        self.stop_api()
        self.redis.stop()


_shared: Stack | None = None


def shared_stack(request) -> Stack:
    """The session's stack; the first fixture that asks starts it and stops it at the session's end."""
    global _shared
    if _shared is None:
        root = Path(tempfile.mkdtemp(prefix="tmt-stack-"))
        # The append-only file on, so the Redis fault tests can restart the shared Redis and lose nothing.
        _shared = Stack(root, aof=True)

        def stop():
            global _shared
            if _shared is not None:
                _shared.stop()
                if not os.environ.get("TMT_KEEP_STACK"):  # keep the logs for a look when asked
                    shutil.rmtree(_shared.root, ignore_errors=True)
                _shared = None

        request.addfinalizer(stop)
    return _shared


SAMPLES = REPO / "samples"


def sample_files(photo: Path | None = None, shape: Path | None = None) -> dict:
    photo = photo or SAMPLES / "exemplar.jpg"
    shape = shape or SAMPLES / "chair.glb"
    return {
        "photo": (photo.name, photo.read_bytes(), "image/jpeg"),
        "shape": (shape.name, shape.read_bytes(), "model/gltf-binary"),
    }


def wait_job(
    client: httpx.Client, job_id: str, timeout: float = 60, until=("succeeded", "failed", "canceled")
):
    seen: list[tuple[str, str | None]] = []

    def done():
        job = client.get(f"/transfer/{job_id}").json()
        step = (job["status"], job["progress"]["stage"])
        if not seen or seen[-1] != step:
            seen.append(step)
        return job if job["status"] in until else None

    job = wait_for(done, timeout, f"job {job_id}", interval=0.1)
    job["_seen"] = seen
    return job
