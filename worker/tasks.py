"""The tasks: thin wrappers that load inputs by job id, call the pipeline and record the outcome.

Every write is keyed by the job id (the record's fields, ``<tenant>/<job>/...`` files), so a job whose
worker was killed runs again from the start and ends in the same state: nothing is lost or doubled.
Bad input fails the job at once with the pipeline's code; only transient I/O (Redis, the storage
volume) is retried, with back-off.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import redis
from celery.exceptions import Reject, SoftTimeLimitExceeded, TimeLimitExceeded
from celery.signals import task_failure

from api.jobs import OPEN, Job, JobStore, connect
from api.queue import TRANSFER_TASK, WEBHOOK_TASK
from api.storage import get_storage
from tmt.errors import InputError
from worker.celery_app import celery_app, settings, state
from worker.progress import JobCanceled, ProgressReporter

log = logging.getLogger("tmt.worker")
TRANSIENT = (redis.ConnectionError, redis.TimeoutError)


def _store() -> JobStore:
    return JobStore(state.redis, settings.job_ttl_s)


def _field(err: InputError, job: Job) -> str | None:
    if err.source == "category":
        return "options.category"
    if err.source == job.inputs.get("photo"):
        return "photo"
    if err.source == job.inputs.get("shape"):
        return "shape"
    return None


def _pipeline_options(job: Job):
    from services.pipeline import TransferOptions

    o = job.options
    return TransferOptions(
        category=o.get("category"),
        up_axis=str(o.get("up_axis", "auto")),
        seed=int(o.get("seed", 0)),
        previews=bool(o.get("previews", True)),
        preview_size=int(o.get("preview_size", 256)),
        match_colour=bool(o.get("match_colour", True)),
        max_faces=settings.max_shape_faces,
        max_pixels=settings.max_image_pixels,
    )


def _encode_previews(previews: dict) -> dict[str, bytes]:
    from services.cli import save_previews

    with tempfile.TemporaryDirectory() as tmp:
        return {p.stem: p.read_bytes() for p in save_previews(previews, Path(tmp))}


def _retry(task, err: Exception):
    """Run the task again later (a storage fault), with doubling back-off. Not for Redis faults: the retry
    is a new broker message, and the broker is the Redis that is away."""
    countdown = min(30.0, settings.task_retry_backoff_s * 2**task.request.retries)
    return task.retry(exc=err, countdown=countdown, max_retries=settings.task_max_retries)


def _storage_failed(job: Job, what: str, err: OSError) -> str:
    """The storage volume stayed full or read-only through every retry: fail the job with its reason (the
    record is in Redis, so it is not lost). Files are written whole or not at all (temp file, rename), and
    a failed job's results are not served, so a result written before the fault is harmless."""
    log.error("job %s: %s after %d tries: %s", job.id, what, settings.task_max_retries + 1, err)
    message = f"{what} after {settings.task_max_retries + 1} tries ({err.strerror or err})"
    _store().fail(job, "storage_unavailable", message)
    _notify(job)
    return "failed"


@contextmanager
def _handed_back_if_redis_is_lost(task: str, job_id: str):
    """Redis away for longer than the worker's client waits (``worker_redis_patience_s``): hand the
    message back rather than fail the task or queue a retry. A retry would be a new message on the Redis
    that is away, and Celery turns a failed retry into a dropped message. A handed-back message is
    requeued at once if the broker connection is up, and otherwise stays unacknowledged in Redis until
    its visibility timeout brings it back; the job then runs again from the start.

    The reason is kept short and unchained on purpose: a long exception chain, passed from the pool
    process while the main process was reconnecting, once crashed the worker's main process."""
    try:
        yield
    except TRANSIENT as err:
        log.warning("%s %s: Redis unreachable past the worker's patience (%s); message handed back", task, job_id, err)
        raise Reject(f"Redis unreachable: {type(err).__name__}", requeue=True) from None


@celery_app.task(name=TRANSFER_TASK, bind=True, acks_late=True, reject_on_worker_lost=True)
def transfer(self, job_id: str) -> str:
    """Run one transfer job; returns its final status."""
    with _handed_back_if_redis_is_lost("job", job_id):
        return _run_transfer(self, job_id)


def _run_transfer(task, job_id: str) -> str:
    store, storage = _store(), get_storage(settings)
    job = None
    try:
        job = store.get(job_id)
        if job is None or job.status not in OPEN:
            return job.status if job else "missing"  # canceled, deleted, or a redelivery of a finished job
        if not store.start(job):
            return "canceled"
        photo = storage.get(job.tenant, job.id, "input/photo")
        shape = storage.get(job.tenant, job.id, "input/shape.glb")
    except OSError as err:
        if job is not None and task.request.retries >= settings.task_max_retries:
            return _storage_failed(job, "the inputs could not be read from storage", err)
        raise _retry(task, err) from err  # nothing computed yet: run the task again later
    if photo is None or shape is None:
        store.fail(job, "input_missing", "the uploaded files are no longer in storage")
        return "failed"

    progress = ProgressReporter(store, job, settings.progress_interval_s, settings.stage_delay_s)
    try:
        result = state.pipeline.run(
            photo,
            shape,
            _pipeline_options(job),
            photo_name=job.inputs.get("photo", "photo"),
            shape_name=job.inputs.get("shape", "shape"),
            progress=progress,
        )
    except InputError as err:
        store.fail(job, err.code, err.message, _field(err, job), progress.durations)
        # Refused input is not kept: the record says why, and there is nothing to download. (Inputs of
        # jobs that fail inside the worker are kept until the job expires, to reproduce the fault.)
        storage.delete_job(job.tenant, job.id)
        _notify(job)
        return "failed"
    except JobCanceled:
        storage.delete_job(job.tenant, job.id)
        return "canceled"
    except SoftTimeLimitExceeded:
        store.fail(
            job,
            "job_timeout",
            f"the job ran longer than {settings.task_soft_time_limit_s} s",
            durations=progress.durations,
        )
        _notify(job)
        return "failed"
    except TRANSIENT:  # Redis away for longer than the worker's client waits: see the task
        raise
    except Exception:
        log.exception("job %s failed", job.id)
        message = f"the transfer failed inside the worker; quote job id {job.id}"
        store.fail(job, "internal_error", message, durations=progress.durations)
        _notify(job)
        return "failed"

    previews = _encode_previews(result.previews)
    files = {
        "result.glb": result.glb,
        "report.json": json.dumps(result.report, indent=2).encode(),
        **{f"previews/{name}.png": data for name, data in previews.items()},
    }
    # Retried here rather than by re-running the task: the result is already computed.
    for attempt in range(settings.task_max_retries + 1):
        try:
            for name, data in files.items():
                storage.put(job.tenant, job.id, name, data)
            break
        except OSError as err:
            if attempt == settings.task_max_retries:
                return _storage_failed(job, "the result could not be written to storage", err)
            log.warning("job %s: writing the result failed (%s); trying again", job.id, err)
            time.sleep(min(30.0, settings.task_retry_backoff_s * 2**attempt))
    if not store.succeed(job, sorted(previews), progress.stage, progress.durations):
        storage.delete_job(job.tenant, job.id)  # canceled while the files were written
        return "canceled"
    _notify(job)
    return "succeeded"


@task_failure.connect
def record_hard_timeout(sender=None, task_id=None, exception=None, args=None, **_kwargs) -> None:
    """A job stopped at the hard time limit (stuck past the soft one, e.g. inside native code).

    Its pool process is gone, so the task cannot record anything; Celery reports the timeout here,
    in the worker's main process. Without this the job would stay "running" for ever.
    """
    if not isinstance(exception, TimeLimitExceeded) or getattr(sender, "name", None) != TRANSFER_TASK or not args:
        return
    store = JobStore(state.redis or connect(settings.redis_url), settings.job_ttl_s)
    job = store.get(str(args[0]))
    message = f"the job was stopped at the hard time limit of {settings.task_time_limit_s} s"
    if job is not None and store.fail(job, "job_timeout", message) and job.options.get("callback_url"):
        celery_app.send_task(WEBHOOK_TASK, args=[job.id])


def _notify(job: Job) -> None:
    """Queue the ended job's webhook if it asked for one (its options are fixed at submission, so no read:
    the webhook task reads the record as it is when it runs)."""
    if job.options.get("callback_url"):
        celery_app.send_task(WEBHOOK_TASK, args=[job.id])


@celery_app.task(name=WEBHOOK_TASK, bind=True, acks_late=True, reject_on_worker_lost=True)
def webhook(self, job_id: str) -> str:
    """POST the finished job's JSON to its callback URL, retried with back-off on transient faults."""
    import httpx

    from api.schemas import TransferPublic
    from api.webhook import CallbackURLError, deliver, resolve_callback

    with _handed_back_if_redis_is_lost("webhook", job_id):
        job = _store().get(job_id)
    if job is None or not job.options.get("callback_url"):
        return "skipped"
    url = job.options["callback_url"]
    try:
        address = resolve_callback(url, settings.webhook_allow_private)
    except CallbackURLError as err:
        log.warning("webhook for job %s not sent: %s", job_id, err)
        return "refused"
    payload = TransferPublic.from_job(job, settings.public_url).model_dump(mode="json")
    backoff = settings.webhook_backoff_s * 2**self.request.retries
    try:
        status = deliver(url, payload, settings.webhook_secret, settings.webhook_timeout_s, address)
    except httpx.HTTPError as err:
        raise self.retry(exc=err, countdown=backoff, max_retries=settings.webhook_retries) from err
    if status >= 500 or status == 429:
        raise self.retry(countdown=backoff, max_retries=settings.webhook_retries)
    if status >= 400:
        log.warning("webhook for job %s refused by the receiver: HTTP %d", job_id, status)
        return "rejected"
    return "delivered"
