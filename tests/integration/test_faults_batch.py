"""``tmt batch`` interrupted part-way (Ctrl-C) and run again: every row gets its result, none fails, and
no row is submitted twice (the second run re-attaches to the first run's jobs by their Idempotency-Keys).
``tmt bench batch`` runs the same with 1,000 rows and SIGKILL."""

from __future__ import annotations

import signal

from tests.conftest import validate_gltf
from tmt.bench.batch import interrupted_batch, write_manifest

ROWS = 6


def test_batch_interrupted_then_resumed(stack, tmp_path):
    index = "tmt:tenant:tenant-b:jobs"
    jobs_before = stack.redis.client.zcard(index)
    manifest = write_manifest(tmp_path / "pairs", ROWS, shapes=2)
    out = tmp_path / "out"
    figures = interrupted_batch(stack.url, "key-b", manifest, out, 2, signal.SIGINT, concurrency=3)

    assert figures["first_run_exit"] == 130, figures  # stopped, and said so
    assert 2 <= figures["results_at_interrupt"] < ROWS
    assert figures["second_run_exit"] == 0, figures["second_run_tail"]
    assert figures["second_run"]["failed"] == 0 and figures["second_run"]["interrupted"] == 0
    assert figures["second_run"]["skipped"] == figures["results_at_interrupt"]
    assert figures["results"] == ROWS
    assert stack.redis.client.zcard(index) - jobs_before == ROWS  # one job per row, none twice
    assert validate_gltf(out / "pair0005" / "result.glb")["numErrors"] == 0
