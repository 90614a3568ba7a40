"""``tmt demo --service``: the whole service on loopback, the bundled sample submitted over HTTP.

Starts redis-server (a temp dir, a free port), one ``tmt worker`` and ``tmt serve`` with the same
commands and settings names as docker-compose.yml, prints the API's URL, submits ``samples/`` with
``tmt submit``'s client (progress on stderr), writes the result GLB, report and previews, prints their
paths and stops what it started. Run it as ``python -m api.demo [--out DIR]`` or via ``tmt demo --service``.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "samples"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(check, timeout: float, what: str, proc: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        if proc.poll() is not None:
            raise RuntimeError(f"{what} exited with {proc.returncode}:\n{log.read_text()[-2000:]}")
        time.sleep(0.1)
    raise TimeoutError(f"{what} did not start within {timeout:.0f} s:\n{log.read_text()[-2000:]}")


def stop_process(proc: subprocess.Popen) -> None:
    """SIGTERM the process group, SIGKILL after 15 s."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def run_service_demo(out: Path, keep_logs: bool = False) -> int:
    import httpx
    import redis

    from api.cli import ApiClient, _bar, download_results

    if not shutil.which("redis-server"):
        print("error: redis-server is not installed (make setup installs it)", file=sys.stderr)
        return 1
    out = Path(out)
    work = Path(tempfile.mkdtemp(prefix="tmt-demo-"))
    redis_port, api_port = _free_port(), _free_port()
    key = secrets.token_urlsafe(16)
    env = {
        **os.environ,
        "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl"),
        "TMT_REDIS_URL": f"redis://127.0.0.1:{redis_port}/0",
        "TMT_STORAGE_DIR": str(work / "artifacts"),
        "TMT_API_KEYS": json.dumps({key: "demo"}),
    }
    procs: list[subprocess.Popen] = []

    def start(name: str, argv: list[str]) -> tuple[subprocess.Popen, Path]:
        log = work / f"{name}.log"
        proc = subprocess.Popen(
            argv, env=env, cwd=REPO, stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True
        )
        procs.append(proc)
        return proc, log

    tmt = [sys.executable, "-m", "tmt.cli"]
    try:
        proc, log = start(
            "redis",
            [
                "redis-server",
                "--port",
                str(redis_port),
                "--bind",
                "127.0.0.1",
                "--dir",
                str(work),
                "--appendonly",
                "yes",
                "--save",
                "",
            ],
        )
        client = redis.Redis(port=redis_port)

        def redis_up() -> bool:
            try:
                return bool(client.ping())
            except redis.ConnectionError:
                return False

        _wait(redis_up, 15, "redis-server", proc, log)
        print(f"demo: redis-server on 127.0.0.1:{redis_port}", file=sys.stderr)
        worker, worker_log = start("worker", [*tmt, "worker", "--concurrency", "1"])
        api, api_log = start("api", [*tmt, "serve", "--host", "127.0.0.1", "--port", str(api_port)])
        url = f"http://127.0.0.1:{api_port}"

        def api_up() -> bool:
            try:
                return httpx.get(f"{url}/healthz", timeout=1).status_code == 200
            except httpx.HTTPError:
                return False

        _wait(api_up, 60, "tmt serve", api, api_log)
        _wait(
            lambda: httpx.get(f"{url}/readyz", timeout=2).status_code == 200,
            120,
            "tmt worker",
            worker,
            worker_log,
        )
        print(
            f"demo: the API is at {url} (web page: {url}/, OpenAPI: {url}/docs); worker ready",
            file=sys.stderr,
        )

        api_client = ApiClient(url, key)
        response = api_client.submit(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb")
        if response.status_code != 202:
            print(f"error: the API refused the sample: {response.text}", file=sys.stderr)
            return 1
        job = response.json()
        print(f"demo: submitted job {job['id']} ({url}{response.headers['Location']})", file=sys.stderr)
        last = [None]

        def show(j: dict) -> None:
            line = _bar(j)
            if line != last[0]:
                print(line, file=sys.stderr, flush=True)
                last[0] = line

        job = api_client.wait(job["id"], show, timeout_s=600)
        if job["status"] != "succeeded":
            print(f"error: the job {job['status']}: {job.get('error')}", file=sys.stderr)
            return 1
        written = download_results(api_client, job, out / "chair.glb", out / "report.json", out / "previews")
        print("wrote:")
        for path in written:
            print(f"  {path}")
        return 0
    finally:
        for proc in reversed(procs):
            stop_process(proc)
        print("demo: stopped redis-server, the worker and the API", file=sys.stderr)
        if keep_logs:
            print(f"demo: logs in {work}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m api.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "demo-service")
    parser.add_argument("--keep-logs", action="store_true")
    args = parser.parse_args(argv)
    return run_service_demo(args.out, args.keep_logs)


if __name__ == "__main__":
    sys.exit(main())
