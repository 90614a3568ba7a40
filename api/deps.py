"""FastAPI dependencies as ``Annotated`` aliases, so routes stay short.

They are ``async def`` although none awaits: none blocks (no I/O, only objects made once and a hash),
and FastAPI runs a plain ``def`` dependency in its thread pool, one hop per dependency per request. Under
load those hops, each waiting for the GIL, were most of a submission's p99 (``tmt bench load``).
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import weakref
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated

import redis
from celery import Celery
from fastapi import Depends, Header, Request

from api.errors import ApiError
from api.jobs import JobStore, connect
from api.jobs_async import AsyncJobStore, JobEvents, connect_async
from api.queue import producer
from api.storage import Storage
from api.storage import get_storage as _storage_for
from tmt.settings import Settings


async def get_settings(request: Request) -> Settings:
    """The settings ``create_app`` was given. Kept on the app rather than set as a dependency override:
    FastAPI rebuilds an override's dependency graph on every request, which was a third of a poll's CPU."""
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


@lru_cache
def redis_for(url: str) -> redis.Redis:
    """One client (and connection pool) per URL for the process."""
    return connect(url)


async def get_redis(settings: SettingsDep) -> redis.Redis:
    return redis_for(settings.redis_url)


RedisDep = Annotated[redis.Redis, Depends(get_redis)]


async def get_store(settings: SettingsDep, client: RedisDep) -> JobStore:
    return JobStore(client, settings.job_ttl_s)


StoreDep = Annotated[JobStore, Depends(get_store)]

# asyncio clients belong to the event loop they were made in (the server's one; each TestClient's own)
_per_loop: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _loop_local(key: tuple, make):
    made = _per_loop.setdefault(asyncio.get_running_loop(), {})
    if key not in made:
        made[key] = make()
    return made[key]


async def get_async_store(settings: SettingsDep) -> AsyncJobStore:
    def make() -> AsyncJobStore:
        return AsyncJobStore(connect_async(settings.redis_url), settings.job_ttl_s)

    return _loop_local(("store", settings.redis_url, settings.job_ttl_s), make)


AsyncStoreDep = Annotated[AsyncJobStore, Depends(get_async_store)]


async def get_events(settings: SettingsDep) -> JobEvents:
    return _loop_local(("events", settings.redis_url), lambda: JobEvents(settings.redis_url))


EventsDep = Annotated[JobEvents, Depends(get_events)]


async def close_loop_clients() -> None:
    """At shutdown: stop this loop's event listeners and close its connections."""
    for made in _per_loop.pop(asyncio.get_running_loop(), {}).values():
        if isinstance(made, JobEvents):
            await made.close()
        else:
            await made.r.aclose()


async def get_storage(settings: SettingsDep) -> Storage:
    return _storage_for(settings)


StorageDep = Annotated[Storage, Depends(get_storage)]


_producers: dict[str, Celery] = {}


async def get_celery(settings: SettingsDep) -> Celery:
    """A Celery app that only sends tasks by name (one per distinct settings; they are created once)."""
    key = settings.model_dump_json()
    if key not in _producers:
        _producers[key] = producer(settings)
    return _producers[key]


CeleryDep = Annotated[Celery, Depends(get_celery)]


@dataclass(frozen=True)
class Tenant:
    name: str


async def get_tenant(settings: SettingsDep, authorization: Annotated[str | None, Header()] = None) -> Tenant:
    """The caller's tenant from ``Authorization: Bearer <key>``."""
    challenge = {"WWW-Authenticate": "Bearer"}
    if not authorization:
        raise ApiError(401, "unauthorized", "send an API key: Authorization: Bearer <key>", headers=challenge)
    scheme, _, key = authorization.partition(" ")
    if scheme.lower() != "bearer" or not key.strip():
        raise ApiError(401, "unauthorized", "use Authorization: Bearer <key>", headers=challenge)
    # Keys are kept as SHA-256 digests; every one is compared, in constant time, with no early exit, so
    # the time taken says nothing about which key (or how much of one) matched.
    digest = hashlib.sha256(key.strip().encode()).digest()
    found = None
    for known, tenant in settings.key_digests():
        if hmac.compare_digest(known, digest):
            found = tenant
    if found is None:
        raise ApiError(401, "invalid_api_key", "the API key is not valid", headers=challenge)
    return Tenant(found)


TenantDep = Annotated[Tenant, Depends(get_tenant)]
