"""``tmt bench batch``: ``tmt batch`` over a manifest of many pairs, interrupted part-way and resumed.

The manifest pairs the bundled photo with generated chairs, each row its own seed (so each row is its own
submission: ``tmt batch`` derives a row's Idempotency-Key from its files and options). The batch is run as
``tmt batch`` in a subprocess, stopped with a signal once some results exist, then run again with the same
command; the checks: every row has its result, 0 failures, and exactly one job per row in the job store
(nothing submitted twice).
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tmt.bench.service import KEY, REPO, SAMPLES, TENANT, TMT, LocalService, cpu_context


def write_manifest(folder: Path, rows: int, shapes: int = 20) -> Path:
    """``folder/manifest.csv``: ``rows`` pairs of the sample photo and ``shapes`` generated chairs."""
    from tmt.shapes import generate_shape, write_glb

    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for k in range(min(rows, shapes)):
        write_glb(generate_shape("chair", seed=500 + k), folder / f"chair{k:03d}.glb")
        names.append(f"chair{k:03d}.glb")
    manifest = folder / "manifest.csv"
    with manifest.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "photo", "shape", "category", "seed"])
        for i in range(rows):
            w.writerow([f"pair{i:04d}", str(SAMPLES / "exemplar.jpg"), names[i % len(names)], "chair", i])
    return manifest


def _results(out: Path) -> int:
    return sum(1 for _ in out.glob("*/result.glb"))


def interrupted_batch(
    api: str,
    key: str,
    manifest: Path,
    out: Path,
    interrupt_after: int,
    sig: int = signal.SIGINT,
    concurrency: int = 4,
    timeout_s: float = 3600,
) -> dict:
    """Run ``tmt batch``, send ``sig`` once ``interrupt_after`` results exist, then run it to the end."""
    argv = [*TMT, "batch", str(manifest), "--api", api, "--key", key, "--out", str(out)]
    argv += ["--concurrency", str(concurrency)]
    log = out.parent / f"{out.name}-batch.log"
    started = time.monotonic()
    with log.open("wb") as fh:
        first = subprocess.Popen(argv, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT)
        deadline = started + timeout_s
        while _results(out) < interrupt_after and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        first.send_signal(sig)
        first_code = first.wait(120)
    interrupted_at = time.monotonic()
    done_before = _results(out)
    second = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=timeout_s, check=False)
    finished = time.monotonic()
    summary = json.loads((out / "summary.json").read_text())
    return {
        "rows": summary["rows"],
        "signal": signal.Signals(sig).name,
        "first_run_exit": first_code,
        "results_at_interrupt": done_before,
        "second_run_exit": second.returncode,
        "second_run": {k: summary[k] for k in ("succeeded", "skipped", "failed", "interrupted")},
        "failures": summary["failures"][:10],
        "results": _results(out),
        "first_run_s": round(interrupted_at - started, 1),
        "second_run_s": round(finished - interrupted_at, 1),
        "second_run_tail": second.stdout[-500:] + second.stderr[-500:],
    }


def bench_batch(
    rows: int, interrupt_after: int, workers: int, sig: str, concurrency: int, keep: bool
) -> dict:
    work = Path(tempfile.mkdtemp(prefix="tmt-bench-batch-"))
    service = LocalService(work / "service", {"TMT_MAX_OPEN_JOBS": str(max(20, concurrency))})
    try:
        service.start_api()
        for _ in range(workers):
            service.start_worker()
        manifest = write_manifest(work / "pairs", rows)
        figures = interrupted_batch(
            service.url,
            KEY,
            manifest,
            work / "out",
            interrupt_after,
            getattr(signal, f"SIG{sig}"),
            concurrency,
        )
        figures["jobs_in_store"] = service.redis.zcard(f"tmt:tenant:{TENANT}:jobs")
        figures["jobs_failed"] = int(service.redis.hget("tmt:metrics:jobs", "failed") or 0)
        figures["workers"] = workers
        figures["jobs_per_minute"] = round(60 * rows / (figures["first_run_s"] + figures["second_run_s"]), 1)
        figures["machine"] = cpu_context()
    finally:
        service.stop()
        if keep:
            print(f"logs and results in {work}", file=sys.stderr)
        else:
            import shutil

            shutil.rmtree(work, ignore_errors=True)
    ok = (
        figures["results"] == rows
        and figures["second_run"]["failed"] == 0
        and figures["jobs_in_store"] == rows
        and figures["second_run_exit"] == 0
    )
    figures["ok"] = ok
    print(
        f"{rows} rows, {workers} workers: {figures['signal']} after {figures['results_at_interrupt']} results "
        f"(first run exit {figures['first_run_exit']}, {figures['first_run_s']} s); resumed: "
        f"{figures['second_run']['succeeded']} succeeded, {figures['second_run']['skipped']} skipped, "
        f"{figures['second_run']['failed']} failed ({figures['second_run_s']} s); {figures['results']} results, "
        f"{figures['jobs_in_store']} jobs in the store (one per row: {figures['jobs_in_store'] == rows}); "
        f"{figures['jobs_per_minute']} jobs/min; {'OK' if ok else 'NOT OK'}"
    )
    return figures
