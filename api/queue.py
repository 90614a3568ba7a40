"""The Celery configuration both halves share; the API only sends tasks by name with it.

JSON only; ``acks_late`` with ``task_reject_on_worker_lost`` (every write is keyed by the job id, so a
re-run is harmless); the Redis visibility timeout above the hard time limit (Settings checks it).
"""

from __future__ import annotations

from celery import Celery

from tmt.settings import Settings

TRANSFER_TASK = "worker.transfer"
WEBHOOK_TASK = "worker.webhook"


def celery_config(settings: Settings) -> dict:
    return {
        "broker_url": settings.redis_url,
        "broker_connection_retry_on_startup": True,
        "broker_transport_options": {
            "visibility_timeout": settings.visibility_timeout_s,
            "unacked_restore_interval": settings.unacked_restore_interval_s,
            # Scan on every sweep: the sweep interval above is already the throttle.
            "unacked_restore_throttle": 1,
        },
        "task_serializer": "json",
        "result_serializer": "json",
        "accept_content": ["json"],
        "task_ignore_result": True,  # the job record in Redis is the result
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "task_default_queue": settings.queue,
        "task_routes": {TRANSFER_TASK: {"queue": settings.queue}, WEBHOOK_TASK: {"queue": settings.queue}},
        "task_soft_time_limit": settings.task_soft_time_limit_s,
        "task_time_limit": settings.task_time_limit_s,
        # A Redis blip must not kill running jobs: they ride it out on the worker's patient client, and
        # their messages stay unacknowledged in Redis meanwhile (stated, as Celery 6 changes the default).
        "worker_cancel_long_running_tasks_on_connection_loss": False,
        "worker_prefetch_multiplier": 1,  # a long job should not hold others back on a busy process
        "worker_hijack_root_logger": False,
    }


def producer(settings: Settings) -> Celery:
    app = Celery("tmt-api")
    app.conf.update(celery_config(settings))
    return app
