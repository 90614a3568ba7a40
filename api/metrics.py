"""Prometheus text for ``/metrics``: requests (this process), jobs by status, stage durations, queue depth.

Request counters live in the API process (each replica is scraped on its own); the job and stage
counters live in Redis, written by the API and the workers, so any replica reports the same totals.
"""

from __future__ import annotations

import threading
import time
from collections import Counter

from starlette.types import ASGIApp, Receive, Scope, Send

_lock = threading.Lock()
_requests: Counter = Counter()  # (method, route, status) -> count
_latency: dict[tuple[str, str], list[float]] = {}  # (method, route) -> [sum_s, count]


def _route_of(scope: Scope) -> str:
    route = scope.get("route")
    return getattr(route, "path", None) or "unmatched"


class RequestMetrics:
    """ASGI middleware counting requests by method, route template and status."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = [500]

        async def _send(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, _send)
        finally:
            key = (scope["method"], _route_of(scope))
            with _lock:
                _requests[(*key, str(status[0]))] += 1
                entry = _latency.setdefault(key, [0.0, 0])
                entry[0] += time.perf_counter() - start
                entry[1] += 1


def _esc(value: str) -> str:
    return value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")


def render(store, queue_depth: int | None, statuses: tuple[str, ...]) -> str:
    lines = [
        "# HELP tmt_http_requests_total HTTP requests handled by this API process.",
        "# TYPE tmt_http_requests_total counter",
    ]
    with _lock:
        requests = sorted(_requests.items())
        latency = sorted((k, tuple(v)) for k, v in _latency.items())
    for (method, route, status), n in requests:
        lines.append(
            f'tmt_http_requests_total{{method="{method}",route="{_esc(route)}",status="{status}"}} {n}'
        )
    lines += [
        "# HELP tmt_http_request_duration_seconds Time to answer HTTP requests.",
        "# TYPE tmt_http_request_duration_seconds summary",
    ]
    for (method, route), (total, n) in latency:
        labels = f'method="{method}",route="{_esc(route)}"'
        lines.append(f"tmt_http_request_duration_seconds_sum{{{labels}}} {total:.6f}")
        lines.append(f"tmt_http_request_duration_seconds_count{{{labels}}} {n}")
    counters = store.job_counters()
    lines += [
        "# HELP tmt_jobs_total Jobs that entered each status (all replicas).",
        "# TYPE tmt_jobs_total counter",
    ]
    for status in statuses:
        lines.append(f'tmt_jobs_total{{status="{status}"}} {counters.get(status, 0)}')
    lines += [
        "# HELP tmt_stage_duration_seconds Time the workers spent in each pipeline stage.",
        "# TYPE tmt_stage_duration_seconds summary",
    ]
    for stage, (total, n) in store.stage_totals().items():
        lines.append(f'tmt_stage_duration_seconds_sum{{stage="{_esc(stage)}"}} {total:.6f}')
        lines.append(f'tmt_stage_duration_seconds_count{{stage="{_esc(stage)}"}} {n}')
    if queue_depth is not None:
        lines += [
            "# HELP tmt_queue_depth Jobs waiting in the broker queue.",
            "# TYPE tmt_queue_depth gauge",
            f"tmt_queue_depth {queue_depth}",
        ]
    return "\n".join(lines) + "\n"
