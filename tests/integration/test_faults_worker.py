"""A worker's pool process killed with SIGKILL in one stage after another of the same job: every attempt
dies at a later stage, and the job still finishes exactly once, with complete, valid files.

(``test_worker_lost.py`` kills the whole worker; ``tmt bench faults`` runs 20 trials of both kinds.)
"""

from __future__ import annotations

import json
import os
import signal

from tests.conftest import validate_gltf
from tests.integration.stack import sample_files, wait_for

KILL_IN = ("segment", "translation", "export", "previews")  # early, middle, late, writing the files


def _pool_pid(stack) -> int:
    """The live pool process (a killed one's heartbeat lingers until its TTL)."""

    def alive():
        pids = [h["pid"] for h in stack.heartbeats() if h["pid"] != stack.worker.pid]
        return next((p for p in pids if os.path.exists(f"/proc/{p}")), None)

    return wait_for(alive, 30, "a live pool process")


def test_killed_in_each_stage_the_job_finishes_once(stack, tmp_path):
    r = stack.redis.client
    succeeded_before = int(r.hget("tmt:metrics:jobs", "succeeded") or 0)
    with stack.client("key-a") as c:
        job_id = c.post("/transfer", files=sample_files()).json()["id"]
        for attempt, stage in enumerate(KILL_IN, start=1):
            wait_for(
                lambda a=attempt, s=stage: (
                    (j := c.get(f"/transfer/{job_id}").json())["attempts"] == a
                    and j["progress"]["stage"] == s
                ),
                60,
                f"attempt {attempt} in {stage}",
                interval=0.02,
            )
            os.kill(_pool_pid(stack), signal.SIGKILL)
        done = wait_for(
            lambda: (j := c.get(f"/transfer/{job_id}").json())["status"] in ("succeeded", "failed") and j,
            90,
            "the job's last attempt",
            interval=0.1,
        )
        assert done["status"] == "succeeded", done
        assert done["attempts"] == len(KILL_IN) + 1

        # Exactly once: one transition to succeeded, no message left to deliver it again.
        assert int(r.hget("tmt:metrics:jobs", "succeeded")) == succeeded_before + 1
        wait_for(lambda: r.hlen("unacked") == 0, 10, "the message acknowledged")
        assert r.llen("transfer") == 0

        # Complete files, each written whole once (no temp files left by the killed attempts).
        job_dir = stack.root / "artifacts" / "tenant-a" / job_id
        names = sorted(p.relative_to(job_dir).as_posix() for p in job_dir.rglob("*") if p.is_file())
        previews = [f"previews/{name}.png" for name in done["links"]["previews"]]
        assert previews and names == sorted(
            ["input/photo", "input/shape.glb", "report.json", "result.glb", *previews]
        )
        glb = tmp_path / "r.glb"
        glb.write_bytes(c.get(done["links"]["result"]).content)
        assert validate_gltf(glb)["numErrors"] == 0
        report = json.loads(c.get(done["links"]["report"]).content)
        assert report["parts"] and report["timings_ms"].keys() >= set(KILL_IN)
