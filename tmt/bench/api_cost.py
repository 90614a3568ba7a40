"""``tmt bench api-cost``: the API's own CPU per request, one client, no worker (jobs stay queued).

One client submits the sample ``--submits`` times, then polls one job ``--polls`` times; the API
process's CPU time (from ``/proc``) over each run, divided by the requests, is its cost per request:
what 50 clients polling take from the cores the workers need. Measured for uvicorn's event loop and
HTTP parser as ``tmt serve`` picks them (uvloop, httptools) and for the pure-Python pair (asyncio, h11).

Also the CPU of the API's Redis client per read of a job record (``HGETALL``, a real record the run
submitted), with redis-py's pure-Python reply parser and with hiredis, which redis-py uses when installed.
"""

from __future__ import annotations

import asyncio
import shutil
import tempfile
import time
from pathlib import Path

from tmt.bench.service import KEY, LocalService, _tree_cpu_s, cpu_context

STACKS = {
    "uvloop+httptools": ["--loop", "uvloop", "--http", "httptools"],
    "asyncio+h11": ["--loop", "asyncio", "--http", "h11"],
}


def _per_request(service: LocalService, requests: int, send) -> dict:
    cpu0, wall0 = _tree_cpu_s(service.api.pid), time.perf_counter()
    for _ in range(requests):
        send()
    cpu, wall = _tree_cpu_s(service.api.pid) - cpu0, time.perf_counter() - wall0
    return {"api_cpu_ms": round(1000 * cpu / requests, 2), "wall_ms": round(1000 * wall / requests, 2)}


def _record_read_cost(redis_url: str, job_id: str, reads: int = 3000) -> dict:
    """CPU per ``HGETALL`` of a job record through ``redis.asyncio``, as the API reads it, for each reply
    parser (microseconds)."""
    import redis.asyncio as aredis
    from redis._parsers import _AsyncHiredisParser, _AsyncRESP3Parser
    from redis.utils import HIREDIS_AVAILABLE

    from api.jobs import job_key

    async def per_read(parser) -> float:
        client = aredis.Redis.from_url(redis_url, decode_responses=True, protocol=3, parser_class=parser)
        try:
            for _ in range(100):  # connect and warm
                await client.hgetall(job_key(job_id))
            cpu0 = time.process_time()
            for _ in range(reads):
                await client.hgetall(job_key(job_id))
            return round(1e6 * (time.process_time() - cpu0) / reads, 1)
        finally:
            await client.aclose()

    parsers = {"python": _AsyncRESP3Parser} | ({"hiredis": _AsyncHiredisParser} if HIREDIS_AVAILABLE else {})
    return {"reads": reads, "cpu_us": {name: asyncio.run(per_read(cls)) for name, cls in parsers.items()}}


def bench_api_cost(submits: int = 200, polls: int = 1000) -> dict:
    import httpx

    from tmt.bench.load import _upload

    body, headers = _upload('{"previews": false}')
    figures: dict = {"machine_before": cpu_context(), "submits": submits, "polls": polls, "stacks": {}}
    for name, extra in STACKS.items():
        work = Path(tempfile.mkdtemp(prefix="tmt-bench-api-cost-"))
        service = LocalService(work, fsync="everysec")
        try:
            service.start_api(1, extra)
            auth = {"Authorization": f"Bearer {KEY}"}
            with httpx.Client(base_url=service.url, headers=auth, timeout=30) as c:

                def submit():
                    return c.post("/transfer", content=body, headers=headers)

                job_id = [submit().json()["id"] for _ in range(5)][-1]  # warm
                figures["stacks"][name] = {
                    "submit": _per_request(service, submits, submit),
                    "poll": _per_request(service, polls, lambda path=f"/transfer/{job_id}": c.get(path)),
                }
            if "record_read" not in figures:
                figures["record_read"] = read = _record_read_cost(service.env["TMT_REDIS_URL"], job_id)
                print(
                    "a job record read (HGETALL) costs the API's Redis client "
                    + ", ".join(f"{us} us of CPU with the {name} parser" for name, us in read["cpu_us"].items()),
                    flush=True,
                )
        finally:
            service.stop()
            shutil.rmtree(work, ignore_errors=True)
        f = figures["stacks"][name]
        print(
            f"{name}: submit {f['submit']['api_cpu_ms']} ms of API CPU ({f['submit']['wall_ms']} ms wall), "
            f"poll {f['poll']['api_cpu_ms']} ms ({f['poll']['wall_ms']} ms wall)",
            flush=True,
        )
    return figures
