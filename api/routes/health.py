"""``/healthz``, ``/readyz`` and ``/metrics``."""

from __future__ import annotations

import redis
from fastapi import APIRouter
from fastapi.responses import JSONResponse, PlainTextResponse

from api import metrics
from api.deps import RedisDep, SettingsDep, StorageDep, StoreDep
from api.jobs import STATUSES, live_workers, worker_error
from api.schemas import Health, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    """The process is up."""
    return Health(status="ok")


@router.get("/readyz", response_model=Readiness, responses={503: {"model": Readiness}})
def readyz(client: RedisDep, storage: StorageDep) -> JSONResponse:
    """Ready when Redis answers, storage is writable and a worker has its models loaded."""
    checks: dict[str, str] = {}
    workers: list[dict] = []
    try:
        client.ping()
        checks["redis"] = "ok"
    except (redis.RedisError, OSError) as err:
        checks["redis"] = f"unreachable: {type(err).__name__}: {err}"
    try:
        storage.check_writable()
        checks["storage"] = "ok"
    except OSError as err:
        checks["storage"] = f"not writable: {err}"
    if checks["redis"] == "ok":
        workers = live_workers(client)
        if workers:
            checks["workers"] = "ok"
        else:
            why = worker_error(client)
            checks["workers"] = f"no worker has its models loaded: {why}" if why else "no worker is running"
    else:
        checks["workers"] = "unknown (Redis unreachable)"
    ready = all(v == "ok" for v in checks.values())
    body = Readiness(status="ready" if ready else "not_ready", checks=checks, workers=workers)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)


@router.get("/metrics", response_class=PlainTextResponse)
def get_metrics(client: RedisDep, store: StoreDep, settings: SettingsDep) -> PlainTextResponse:
    """Prometheus metrics."""
    try:
        depth = int(client.llen(settings.queue))
    except (redis.RedisError, OSError):  # metrics must not fail because the broker is down
        depth = None
    return PlainTextResponse(metrics.render(store, depth, STATUSES), media_type="text/plain; version=0.0.4")
