"""FastAPI dependencies as ``Annotated`` aliases, so routes stay short.

They are ``async def`` although none awaits: none blocks (no I/O, only objects made once and a hash),
and FastAPI runs a plain ``def`` dependency in its thread pool, one hop per dependency per request. Under
load those hops, each waiting for the GIL, were most of a submission's p99 (``tmt bench load``).
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated

import redis
from celery import Celery
from fastapi import Depends, Header

from api.errors import ApiError
from api.jobs import JobStore, connect
from api.queue import producer
from api.storage import Storage
from api.storage import get_storage as _storage_for
from tmt.settings import Settings, get_settings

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
