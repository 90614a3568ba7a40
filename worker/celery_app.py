"""The worker's Celery app, and the per-process state created after the fork.

The pipeline (onnxruntime sessions, the offscreen renderer) is created in ``worker_process_init``, once
per pool process, never in the parent: an EGL context or an onnxruntime thread pool does not survive
a fork. Each process then writes a heartbeat with its model hashes, which ``/readyz`` reads.
"""

from __future__ import annotations

import logging
import os
import socket
import threading

import redis
from celery import Celery
from celery.signals import worker_process_init, worker_process_shutdown

from api.jobs import clear_heartbeat, connect, set_worker_error, write_heartbeat
from api.queue import celery_config
from tmt.settings import get_settings

log = logging.getLogger("tmt.worker")
settings = get_settings()
celery_app = Celery("tmt")
celery_app.conf.update(celery_config(settings))
celery_app.conf.include = ["worker.tasks"]


class _ProcessState:
    pipeline = None
    redis = None
    stop = threading.Event()


state = _ProcessState()


def _heartbeat_loop(host: str, pid: int, models: dict[str, str]) -> None:
    while not state.stop.wait(settings.worker_heartbeat_s):
        try:
            write_heartbeat(state.redis, host, pid, models, ttl_s=3 * settings.worker_heartbeat_s)
        except redis.RedisError:  # Redis away for a moment: the next beat tries again
            log.warning("heartbeat failed", exc_info=True)


@worker_process_init.connect
def _init_process(**_) -> None:
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from services.pipeline import TransferPipeline

    state.redis = connect(settings.redis_url, patience_s=settings.worker_redis_patience_s)
    pipeline = TransferPipeline(models_dir=settings.models_dir)
    pipeline.load_models()  # a ModelError here was already refused by `tmt worker`'s pre-flight
    state.pipeline = pipeline
    host, pid = socket.gethostname(), os.getpid()
    models = pipeline.model_hashes
    write_heartbeat(state.redis, host, pid, models, ttl_s=3 * settings.worker_heartbeat_s)
    set_worker_error(state.redis, None)
    threading.Thread(target=_heartbeat_loop, args=(host, pid, models), daemon=True).start()
    log.info("worker process %d ready, models %s", pid, {k: v[:12] for k, v in models.items()})


@worker_process_shutdown.connect
def _shutdown_process(**_) -> None:
    state.stop.set()
    if state.redis is not None:
        try:
            clear_heartbeat(state.redis, socket.gethostname(), os.getpid())
        except redis.RedisError:  # the key expires by itself
            log.debug("could not clear the heartbeat", exc_info=True)
    if state.pipeline is not None:
        state.pipeline.close()
