"""``tmt bench scaling``: how well the machine itself runs two processes at once.

The pipeline (the sample, previews off, one thread) runs in one process, then in two at the same time,
with no service around it: the second figure over the first is the ceiling for ``tmt bench load``'s
2x1 / 1x1 throughput ratio on this machine, before the API, Redis and the clients take their share of
the cores. A pure-Python loop is measured the same way, as a check that needs no memory bandwidth.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

from tmt.bench.service import SAMPLES, cpu_context

SINGLE_THREAD = {"OMP_NUM_THREADS": "1", "TMT_ORT_THREADS": "1", "LP_NUM_THREADS": "1"}


def _child(kind: str, count: int) -> None:
    """Runs in a child process: ``count`` units of work after one warm-up, prints units per second."""
    if kind == "python":
        started, total = time.perf_counter(), 0
        for i in range(count * 1_000_000):
            total += i * i
    else:
        from services.pipeline import TransferOptions, TransferPipeline

        pipeline = TransferPipeline()
        pipeline.load_models()
        photo, shape = (SAMPLES / "exemplar.jpg").read_bytes(), (SAMPLES / "chair.glb").read_bytes()
        options = TransferOptions(previews=False)
        pipeline.run(photo, shape, options)
        started = time.perf_counter()
        for _ in range(count):
            pipeline.run(photo, shape, options)
    print(json.dumps({"per_second": count / (time.perf_counter() - started)}))


def _rates(kind: str, count: int, processes: int) -> list[float]:
    env = {**os.environ, **SINGLE_THREAD, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    code = f"from tmt.bench.scaling import _child; _child({kind!r}, {count})"
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE)
        for _ in range(processes)
    ]
    return [json.loads(p.communicate()[0])["per_second"] for p in procs]


def bench_scaling(jobs: int = 25, python_units: int = 30, rounds: int = 2) -> dict:
    figures: dict = {"machine_before": cpu_context(), "rounds": rounds, "work": {}}
    for kind, count in (("pipeline", jobs), ("python", python_units)):
        ratios = []
        for _ in range(rounds):  # alone, then two at once, alternating: slow drift hits both
            alone = _rates(kind, count, 1)[0]
            pair = _rates(kind, count, 2)
            ratios.append(round(sum(pair) / alone, 3))
        figures["work"][kind] = {"count": count, "two_over_one": ratios, "median": statistics.median(ratios)}
        print(f"{kind}: two processes at once / one alone = {ratios} (the ceiling for 2x1 / 1x1)", flush=True)
    figures["machine_after"] = cpu_context()
    return figures
