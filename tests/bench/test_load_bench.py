"""``tmt bench load`` at a tiny size: the benchmark still runs end to end and reports what it claims."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.integration.stack import REPO


def test_load_benchmark_runs_and_reports(tmp_path):
    out = tmp_path / "load.json"
    argv = [sys.executable, "-m", "tmt.cli", "bench", "load", "--jobs", "4", "--clients", "2", "--layouts", "1x1"]
    argv += ["--wait", "20", "--ramp", "0.2", "--json", str(out)]
    run = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    figures = json.loads(out.read_text())
    layout = figures["layouts"]["1x1"]
    assert layout["succeeded"] == 4 and layout["errors"] == 0
    assert 0 < layout["submit_ms"]["p50"] <= layout["submit_ms"]["p99"]
    assert layout["jobs_per_minute"] > 0 and layout["workers_peak_rss_mb"] > 100
    roles = layout["cpu"]["by_role_cores"]
    assert {"worker_main", "worker_pool", "api", "redis", "clients"} == roles.keys()
    assert roles["worker_pool"] > roles["api"] > 0  # the pool process did the inference
    assert figures["settings"]["long_poll_wait_s"] == 20 and "1x1:" in run.stdout
