"""Builds the FastAPI app (``uvicorn api.main:app`` or ``tmt serve``)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from contextlib import asynccontextmanager

import anyio
from fastapi import FastAPI
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles

from api import errors
from api.deps import close_loop_clients, redis_for
from api.jobs import JobStore
from api.metrics import RequestMetrics
from api.routes import health, materials, transfer, web
from api.storage import get_storage
from tmt.settings import Settings, get_settings

log = logging.getLogger("tmt.api")


async def _sweep_forever(settings: Settings) -> None:
    """Remove expired jobs and their files (idempotent, so several replicas may all run it)."""
    store = JobStore(redis_for(settings.redis_url), settings.job_ttl_s)
    storage = get_storage(settings)
    while True:
        try:
            removed = await anyio.to_thread.run_sync(store.expire_due, storage)
            if removed:
                log.info("expired %d finished jobs", removed)
        except Exception:
            log.warning("the expiry sweep failed; retrying later", exc_info=True)
        await asyncio.sleep(settings.sweep_interval_s)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        task = asyncio.create_task(_sweep_forever(settings))
        yield
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await close_loop_clients()

    app = FastAPI(
        title="TMT",
        version="0.1.0",
        summary="Photo-to-shape material transfer: a photo and a segmented GLB in, a PBR-textured GLB out.",
        lifespan=lifespan,
    )

    app.state.settings = settings  # what api.deps.get_settings gives the routes
    errors.install(app)
    app.add_middleware(RequestMetrics)
    for router in (transfer.router, materials.router, health.router, web.router):
        for route in router.routes:  # each route's one-line docstring is its OpenAPI summary
            if isinstance(route, APIRoute) and not route.summary and route.endpoint.__doc__:
                route.summary = route.endpoint.__doc__.strip().splitlines()[0]
        app.include_router(router)
    app.mount("/static", StaticFiles(directory=web.STATIC), name="static")
    return app


def app_from_env() -> FastAPI:
    """The factory ``tmt serve`` gives uvicorn: settings from the environment, checked at start-up."""
    return create_app()
