"""``tmt bench faults``: a worker killed with SIGKILL in each stage of a job, trial after trial.

Each trial submits a job, waits until its progress reports the chosen stage, and kills either the pool
process running it (Celery's main process sees it go and requeues the job at once: acks_late with
reject_on_worker_lost) or the whole worker, main process and pool, which is restarted at once as a
supervisor would (its job comes back after the Redis visibility timeout). The job must finish exactly
once: status succeeded after two attempts, one transition to succeeded, its message acknowledged, its
files complete (the result passes the glTF validator, the report parses, no temp files), and the
recovery time is the time from the kill to the job's success.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from tmt.bench.service import KEY, REPO, SAMPLES, TENANT, LocalService, cpu_context, wait_until

# Short limits so a whole-worker kill comes back quickly (jobs take ~2 s here).
SETTINGS = {
    "TMT_STAGE_DELAY_S": "0.2",  # the window in which a trial's kill lands after its stage is reported
    "TMT_TASK_SOFT_TIME_LIMIT_S": "6",
    "TMT_TASK_TIME_LIMIT_S": "7",
    "TMT_VISIBILITY_TIMEOUT_S": "8",
    "TMT_UNACKED_RESTORE_INTERVAL_S": "1",
    "TMT_WORKER_HEARTBEAT_S": "1",
}


def _validate(path: Path) -> int | None:
    """The glTF-Validator's error count (None when node or the validator is missing)."""
    script = REPO / "tools" / "validate_gltf.mjs"
    try:
        proc = subprocess.run(
            ["node", str(script), str(path)], capture_output=True, text=True, timeout=120, check=False
        )
        return int(json.loads(proc.stdout.strip().splitlines()[-1])["numErrors"])
    except (OSError, ValueError, IndexError, KeyError):
        return None


def _files_complete(job_dir: Path, job: dict) -> bool:
    names = sorted(p.relative_to(job_dir).as_posix() for p in job_dir.rglob("*") if p.is_file())
    previews = [f"previews/{n}.png" for n in job["links"]["previews"]]
    expected = sorted(["input/photo", "input/shape.glb", "report.json", "result.glb", *previews])
    try:
        json.loads((job_dir / "report.json").read_text())
    except (OSError, ValueError):
        return False
    return names == expected


def _trial(service: LocalService, c, stage: str, kind: str, scratch: Path) -> dict:
    r = service.redis
    succeeded_before = int(r.hget("tmt:metrics:jobs", "succeeded") or 0)
    files = {
        "photo": ("exemplar.jpg", (SAMPLES / "exemplar.jpg").read_bytes(), "image/jpeg"),
        "shape": ("chair.glb", (SAMPLES / "chair.glb").read_bytes(), "model/gltf-binary"),
    }
    job_id = c.post("/transfer", files=files).json()["id"]
    wait_until(
        lambda: (
            (j := c.get(f"/transfer/{job_id}").json())["progress"]["stage"] == stage and j["attempts"] == 1
        ),
        60,
        f"the job in {stage}",
        interval=0.01,
    )
    worker = service.workers[0]
    if kind == "pool":
        os.kill(service.pool_pids(worker)[0], signal.SIGKILL)
        killed = time.monotonic()
    else:
        service.kill_worker(worker)
        killed = time.monotonic()
        service.start_worker()  # a supervisor's restart
    rerun = wait_until(
        lambda: c.get(f"/transfer/{job_id}").json()["attempts"] >= 2 and time.monotonic(), 120, "the re-run"
    )
    job = wait_until(
        lambda: (
            (j := c.get(f"/transfer/{job_id}").json())["status"] in ("succeeded", "failed", "canceled") and j
        ),
        120,
        "the job's end",
    )
    done = time.monotonic()
    wait_until(lambda: r.hlen("unacked") == 0, 30, "the message acknowledged")
    glb = scratch / f"{job_id}.glb"
    validator_errors = None
    if job["status"] == "succeeded":
        glb.write_bytes(c.get(f"/transfer/{job_id}/result.glb").content)
        validator_errors = _validate(glb)
    once = int(r.hget("tmt:metrics:jobs", "succeeded") or 0) - succeeded_before == 1
    complete = job["status"] == "succeeded" and _files_complete(
        service.work / "artifacts" / TENANT / job_id, job
    )
    ok = (
        job["status"] == "succeeded"
        and job["attempts"] == 2
        and once
        and complete
        and validator_errors == 0
        and r.llen("transfer") == 0
    )
    return {
        "stage": stage,
        "kill": kind,
        "status": job["status"],
        "attempts": job["attempts"],
        "succeeded_once": once,
        "files_complete": complete,
        "validator_errors": validator_errors,
        "ok": ok,
        "rerun_after_s": round(rerun - killed, 2),
        "recovery_s": round(done - killed, 2),
    }


def bench_faults(trials: int) -> dict:
    import httpx

    from services.pipeline import STAGES

    stages = [name for name, _ in STAGES]
    work = Path(tempfile.mkdtemp(prefix="tmt-bench-faults-"))
    service = LocalService(work, SETTINGS)
    results = []
    try:
        service.start_api()
        service.start_worker()
        with httpx.Client(base_url=service.url, headers={"Authorization": f"Bearer {KEY}"}, timeout=30) as c:
            for i in range(trials):
                # Stages in turn; the kind alternates so that over 18 trials every stage sees both kills.
                result = _trial(service, c, stages[i % len(stages)], ("pool", "worker")[i % 2], work)
                results.append(result)
                print(
                    f"trial {i + 1:2d}: kill {result['kill']:6s} in {result['stage']:11s} -> {result['status']}"
                    f" after {result['attempts']} attempts, once {result['succeeded_once']}, files complete"
                    f" {result['files_complete']}, validator errors {result['validator_errors']};"
                    f" re-run after {result['rerun_after_s']} s, done {result['recovery_s']} s after the kill",
                    flush=True,
                )
    finally:
        service.stop()
        import shutil

        shutil.rmtree(work, ignore_errors=True)
    by_kind: dict = {}
    for kind in ("pool", "worker"):
        mine = [r for r in results if r["kill"] == kind]
        if mine:
            rec = sorted(r["recovery_s"] for r in mine)
            by_kind[kind] = {
                "trials": len(mine),
                "ok": sum(r["ok"] for r in mine),
                "recovery_s_median": rec[len(rec) // 2],
                "recovery_s_max": rec[-1],
            }
    figures = {
        "trials": len(results),
        "ok": sum(r["ok"] for r in results),
        "by_kill": by_kind,
        "settings": SETTINGS,
        "machine": cpu_context(),
        "results": results,
    }
    print(f"{figures['ok']}/{figures['trials']} trials: the job finished exactly once with complete files")
    for kind, f in by_kind.items():
        print(
            f"  kill {kind}: {f['ok']}/{f['trials']} ok, recovery median {f['recovery_s_median']} s,"
            f" max {f['recovery_s_max']} s"
        )
    return figures
