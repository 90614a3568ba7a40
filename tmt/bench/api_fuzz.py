"""``tmt bench api-fuzz``: schemathesis against the running API's OpenAPI spec; the figure is 5xx = 0.

It starts what the service needs on loopback (redis-server on a free port in a temporary directory, and
``tmt serve``; no worker, so submitted jobs stay queued and the open-job limit answers 429), runs
``schemathesis run`` (from its own venv, ``make setup-bench``: it pins versions of hypothesis and
friends of its own) with the ``not_a_server_error`` check and a bounded number of examples per
operation, and counts the server errors two ways: schemathesis's failures, and the API's own log of
unhandled errors (each 500 is logged with its request id). ``/readyz`` is left out: with no worker it
answers 503 ``not_ready`` by design.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import httpx

KEY = "api-fuzz-key"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(url: str, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the API exited with {proc.returncode}")
        try:
            if httpx.get(url, timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise TimeoutError(f"{url} did not answer in {timeout} s")


def find_schemathesis(explicit: str | None) -> str:
    repo = Path(__file__).resolve().parents[2]
    for candidate in (
        explicit,
        str(repo / ".venv-bench" / "bin" / "schemathesis"),
        shutil.which("schemathesis"),
    ):
        if candidate and Path(candidate).is_file():
            return candidate
    raise SystemExit("schemathesis not found: run `make setup-bench` (it installs requirements-bench.lock)")


def run_api_fuzz(max_examples: int, max_time_s: int, schemathesis: str, report_dir: Path) -> dict:
    root = Path(tempfile.mkdtemp(prefix="tmt-api-fuzz-"))
    redis_port, api_port = _free_port(), _free_port()
    url = f"http://127.0.0.1:{api_port}"
    redis_proc = subprocess.Popen(
        ["redis-server", "--port", str(redis_port), "--bind", "127.0.0.1", "--dir", str(root), "--save", ""],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    env = {
        **os.environ,
        "TMT_ENVIRONMENT": "development",
        "TMT_REDIS_URL": f"redis://127.0.0.1:{redis_port}/0",
        "TMT_STORAGE_DIR": str(root / "artifacts"),
        "TMT_API_KEYS": json.dumps({KEY: "fuzz"}),
        "TMT_MAX_UPLOAD_BYTES": "2000000",
        "TMT_MAX_OPEN_JOBS": "5",
    }
    log_path = root / "api.log"
    api = subprocess.Popen(
        [sys.executable, "-m", "tmt.cli", "serve", "--host", "127.0.0.1", "--port", str(api_port)],
        env=env,
        stdout=log_path.open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        _wait(f"{url}/healthz", api, 60)
        report_dir.mkdir(parents=True, exist_ok=True)
        command = [
            schemathesis,
            "run",
            f"{url}/openapi.json",
            "--checks",
            "not_a_server_error",
            "--max-examples",
            str(max_examples),
            "--max-time",
            str(max_time_s),
            "--workers",
            "1",
            "--header",
            f"Authorization: Bearer {KEY}",
            "--request-timeout",
            "10",
            "--continue-on-failure",
            "--suppress-health-check",
            "all",
            "--report",
            "junit",
            "--report-dir",
            str(report_dir),
            "--seed",
            "7",
            # /readyz answers 503 by design here (no worker runs): it is the documented not-ready answer
            "--exclude-path",
            "/readyz",
        ]
        started = time.perf_counter()
        proc = subprocess.run(command, capture_output=True, text=True, timeout=max_time_s + 600, check=False)
        seconds = time.perf_counter() - started
    finally:
        os.killpg(api.pid, 15)
        api.wait(10)
        redis_proc.terminate()
        redis_proc.wait(10)
    output = proc.stdout + proc.stderr
    (report_dir / "schemathesis.txt").write_text(output)
    api_log = log_path.read_text(errors="replace")
    shutil.rmtree(root, ignore_errors=True)
    figures = {
        "command": " ".join(command[:2] + ["<url>/openapi.json"] + command[3:]),
        "exit_code": proc.returncode,
        "seconds": round(seconds, 1),
        "server_errors_logged_by_api": len(re.findall(r"unhandled error in", api_log)),
        "api_log_tracebacks": api_log.count("Traceback"),
    }
    junits = sorted(report_dir.glob("*.xml"))
    if junits:
        suite = ET.parse(junits[-1]).getroot()
        suites = [suite] if suite.tag == "testsuite" else list(suite.iter("testsuite"))
        figures["operations"] = sum(int(s.get("tests", 0)) for s in suites)
        figures["operations_failed"] = sum(
            int(s.get("failures", 0)) + int(s.get("errors", 0)) for s in suites
        )
        figures["failures"] = [
            {"operation": case.get("name"), "message": (f.get("message") or f.text or "")[:400]}
            for case in suite.iter("testcase")
            for f in list(case.iter("failure")) + list(case.iter("error"))
        ][:20]
    summary = [
        line for line in output.splitlines() if re.search(r"\d+ (passed|failed|errored)|generated", line)
    ]
    figures["summary"] = summary[-6:]
    return figures
