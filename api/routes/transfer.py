"""``/transfer``: submit a job, poll or stream its status, download its results, cancel it."""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import time
from typing import Annotated

import anyio
from fastapi import APIRouter, File, Form, Header, Query, Request, Response, UploadFile
from fastapi.responses import StreamingResponse
from pydantic import ValidationError

from api.deps import AsyncStoreDep, CeleryDep, EventsDep, SettingsDep, StorageDep, StoreDep, TenantDep
from api.errors import ApiError, not_found, unavailable
from api.jobs import TERMINAL, IdempotencyConflict, Job, JobLimitError
from api.jobs_async import AsyncJobStore, JobEvents, wait_until_settled
from api.queue import TRANSFER_TASK
from api.schemas import ErrorBody, TransferCreate, TransferPublic, TransfersPublic
from api.uploads import check_filename, check_photo, check_shape
from api.webhook import CallbackURLError, check_callback_url
from export.variants import UnknownVariant, select_variants

log = logging.getLogger("tmt.api")
router = APIRouter(prefix="/transfer", tags=["transfer"])
ERRORS = {s: {"model": ErrorBody} for s in (400, 401, 404, 409, 413, 415, 422, 429, 503)}
MAX_WAIT_S = 30.0  # a long poll answers before common proxy timeouts (60 s)
MAX_OFFSET = 1_000_000_000  # Redis takes 64-bit ranges; a larger offset would be a 500, not an empty page
SSE_KEEPALIVE_S = 15.0


class _PhaseClock:
    """Times the phases of a submission, for the ``Server-Timing`` header (the load benchmark reads it)."""

    def __init__(self) -> None:
        self.last, self.phases = time.perf_counter(), []

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.phases.append((name, (now - self.last) * 1000.0))
        self.last = now

    def header(self) -> str:
        return ", ".join(f"{name};dur={ms:.1f}" for name, ms in self.phases)


def _owned(store, job_id: str, tenant: str) -> Job:
    job = store.get(job_id, tenant)
    if job is None:  # another tenant's job is indistinguishable from no job
        raise not_found()
    return job


async def _owned_async(store: AsyncJobStore, job_id: str, tenant: str) -> Job:
    job = await store.get(job_id, tenant)
    if job is None:
        raise not_found()
    return job


async def _parse_options(raw: str | None, settings) -> TransferCreate:
    try:
        options = TransferCreate.model_validate_json(raw) if raw else TransferCreate()
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        field = f"options.{where}" if where else "options"
        raise ApiError(422, "invalid_options", f"{field}: {first['msg']}", field) from None
    if options.callback_url is not None:
        try:
            # In a thread: resolving the host may take seconds, which the event loop must not wait out.
            await anyio.to_thread.run_sync(
                check_callback_url, str(options.callback_url), settings.webhook_allow_private
            )
        except CallbackURLError as err:
            raise ApiError(422, "callback_url_not_allowed", str(err), "options.callback_url") from None
    return options


async def _withdraw(store: AsyncJobStore, storage, job: Job) -> None:
    """Undo a submission that could not be stored or queued: no record, no files, no open-job slot, so no
    queued job waits for inputs or a message that do not exist (and its Idempotency-Key is free again)."""
    try:
        await store.delete(job)
    finally:
        await anyio.to_thread.run_sync(storage.delete_job, job.tenant, job.id)


class _StorageFailed(Exception):
    """The inputs could not be written (told apart from the broker's errors, which come after)."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


def _store_and_queue(storage, celery, job: Job, photo: bytes, shape: bytes, clock: _PhaseClock) -> None:
    """Write the inputs, then queue the job's message: the message only once its inputs are there."""
    try:
        storage.put(job.tenant, job.id, "input/photo", photo)
        storage.put(job.tenant, job.id, "input/shape.glb", shape)
    except OSError as err:
        raise _StorageFailed(err) from err
    clock.lap("storage")
    celery.send_task(TRANSFER_TASK, args=[job.id], task_id=job.id)
    clock.lap("queue")


@router.post(
    "",
    status_code=202,
    response_model=TransferPublic,
    responses={**ERRORS, 202: {"description": "queued; Location names the job"}},
)
async def submit_transfer(
    request: Request,
    response: Response,
    tenant: TenantDep,
    settings: SettingsDep,
    store: AsyncStoreDep,
    storage: StorageDep,
    celery: CeleryDep,
    photo: Annotated[UploadFile, File(description="JPEG, PNG or WebP photo of the exemplar")],
    shape: Annotated[UploadFile, File(description="segmented binary glTF (one node per part)")],
    options: Annotated[
        str | None, Form(description="JSON: category, up_axis, seed, previews, preview_size, match_colour, callback_url")
    ] = None,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> TransferPublic:
    """Submit a photo and a shape; the job runs on a worker."""
    # In the event loop: the checks are a few milliseconds of parsing, and only the file writes and the
    # broker's client (both blocking) go to a thread.
    length = int(request.headers.get("content-length") or 0)
    if length > 2 * settings.max_upload_bytes + 1_000_000:
        raise ApiError(413, "upload_too_large", "the request is larger than two uploads at the size limit")
    clock = _PhaseClock()
    opts = await _parse_options(options, settings)
    check_filename(photo, "photo")
    check_filename(shape, "shape")
    photo_bytes = await check_photo(photo, settings.max_upload_bytes, settings.max_image_pixels)
    shape_bytes = await check_shape(shape, settings.max_upload_bytes, settings.max_shape_faces)
    clock.lap("checks")

    options_dict = opts.model_dump(mode="json")
    fingerprint = hashlib.sha256(
        hashlib.sha256(photo_bytes).digest()
        + hashlib.sha256(shape_bytes).digest()
        + json.dumps(options_dict, sort_keys=True).encode()
    ).hexdigest()
    inputs = {"photo": (photo.filename or "photo")[:200], "shape": (shape.filename or "shape.glb")[:200]}
    try:
        job, created = await store.create(
            tenant.name,
            options=options_dict,
            inputs=inputs,
            max_open=settings.max_open_jobs,
            idempotency_key=idempotency_key,
            fingerprint=fingerprint,
        )
        clock.lap("record")
    except JobLimitError:
        raise ApiError(
            429,
            "too_many_open_jobs",
            f"{settings.max_open_jobs} jobs are already queued or running; wait for one to finish",
            headers={"Retry-After": "5"},
        ) from None
    except IdempotencyConflict:
        raise ApiError(
            409,
            "idempotency_key_reused",
            "this Idempotency-Key was used for a different submission",
            "Idempotency-Key",
        ) from None
    if created:
        try:
            # One trip to a thread for both blocking steps: under load each trip waits for a busy core.
            await anyio.to_thread.run_sync(
                _store_and_queue, storage, celery, job, photo_bytes, shape_bytes, clock
            )
        except _StorageFailed as failed:
            await _withdraw(store, storage, job)
            log.warning("storage not writable, job %s withdrawn: %s", job.id, failed.error)
            raise unavailable("storage_unavailable", "the artifact storage", failed.error.strerror) from None
        except Exception:
            await _withdraw(store, storage, job)
            raise  # the handlers answer 503 queue_unavailable for the broker, 500 for anything else
        log.info("job %s queued for tenant %s", job.id, tenant.name)
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/transfer/{job.id}"
    response.headers["Server-Timing"] = clock.header()
    return TransferPublic.from_job(job)


@router.get("", response_model=TransfersPublic, responses=ERRORS)
async def list_transfers(
    tenant: TenantDep,
    store: AsyncStoreDep,
    settings: SettingsDep,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
) -> TransfersPublic:
    """List the caller's jobs, newest first."""
    jobs, total = await store.list(tenant.name, offset, min(limit, settings.page_size_max))
    return TransfersPublic(
        data=[TransferPublic.from_job(j) for j in jobs], count=total, offset=offset, limit=limit
    )


@router.get("/{job_id}", response_model=TransferPublic, responses=ERRORS)
async def get_transfer(
    job_id: str,
    tenant: TenantDep,
    store: AsyncStoreDep,
    events: EventsDep,
    wait: Annotated[
        float,
        Query(
            ge=0,
            le=MAX_WAIT_S,
            description="long poll: answer once the job has ended, or after this many seconds at most",
        ),
    ] = 0,
    after_version: Annotated[
        int | None,
        Query(ge=0, le=MAX_OFFSET, description="with wait: answer as soon as the job's version is above this"),
    ] = None,
) -> TransferPublic:
    """A job's status, progress, error and result links."""
    if wait <= 0:
        return TransferPublic.from_job(await _owned_async(store, job_id, tenant.name))
    # Its first read answers at once for a settled job: no separate read before it.
    job = await wait_until_settled(store, events, job_id, tenant.name, wait, after_version)
    if job is None:  # no such job, another tenant's, or deleted while we waited
        raise not_found()
    return TransferPublic.from_job(job)


@router.get(
    "/{job_id}/events",
    responses={**ERRORS, 200: {"content": {"text/event-stream": {}}, "description": "status events"}},
)
async def transfer_events(
    job_id: str, request: Request, tenant: TenantDep, store: AsyncStoreDep, events: EventsDep
) -> StreamingResponse:
    """A server-sent-events stream of the job's status until it ends."""
    await _owned_async(store, job_id, tenant.name)
    return StreamingResponse(
        _status_stream(store, events, job_id, tenant.name, request),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


async def _status_stream(store: AsyncJobStore, events: JobEvents, job_id: str, tenant: str, request: Request):
    """An event per version of the record, woken by the job's pub/sub channel; a comment line keeps a
    quiet connection open through proxies."""
    version = -1
    async with events.watch(job_id) as changed:
        while True:
            changed.clear()  # before the read: a change during it sets the event again
            current = await store.get(job_id, tenant)
            if current is None:
                yield 'event: gone\ndata: {"status": "deleted"}\n\n'
                return
            if current.version != version:
                version = current.version
                data = TransferPublic.from_job(current).model_dump_json()
                yield f"id: {version}\nevent: status\ndata: {data}\n\n"
                if current.status in TERMINAL:
                    return
            if await request.is_disconnected():
                return
            try:
                await asyncio.wait_for(changed.wait(), SSE_KEEPALIVE_S)
            except TimeoutError:
                yield ": keep-alive\n\n"


def _artifact(store, storage, job_id: str, tenant: str, name: str, media_type: str) -> Response:
    job = _owned(store, job_id, tenant)
    if job.status != "succeeded":
        raise ApiError(
            409, "result_not_ready", f"the job is {job.status}; results exist once it has succeeded"
        )
    data = storage.get(tenant, job.id, name)
    if data is None:
        raise not_found("file")
    return Response(data, media_type=media_type, headers={"Cache-Control": "private, max-age=3600"})


@router.get(
    "/{job_id}/result.glb",
    response_class=Response,
    responses={**ERRORS, 200: {"content": {"model/gltf-binary": {}}, "description": "the textured GLB"}},
)
def get_result(
    job_id: str,
    tenant: TenantDep,
    store: StoreDep,
    storage: StorageDep,
    variant: Annotated[
        list[str],
        Query(
            description="KHR_materials_variants names to make the default materials, applied in order (the "
            "web page sends the user's choices: '<part>: <material name>')",
        ),
    ] = [],  # noqa: B006 - FastAPI copies a Query default per request
) -> Response:
    """The result: the shape with PBR materials, as a binary glTF (with ``variant``, the choices baked in)."""
    response = _artifact(store, storage, job_id, tenant.name, "result.glb", "model/gltf-binary")
    if not variant:
        return response
    try:
        data = select_variants(response.body, variant)
    except UnknownVariant as err:
        raise ApiError(422, "unknown_variant", str(err), "variant") from None
    except ValueError as err:
        raise ApiError(422, "too_many_variants", str(err), "variant") from None
    return Response(data, media_type="model/gltf-binary", headers={"Cache-Control": "private, max-age=3600"})


@router.get(
    "/{job_id}/report.json",
    response_class=Response,
    responses={**ERRORS, 200: {"content": {"application/json": {}}, "description": "the report"}},
)
def get_report(job_id: str, tenant: TenantDep, store: StoreDep, storage: StorageDep) -> Response:
    """The report: camera, parts with their materials and alternatives, timings, model hashes."""
    return _artifact(store, storage, job_id, tenant.name, "report.json", "application/json")


@router.get(
    "/{job_id}/previews/{name}.png",
    response_class=Response,
    responses={**ERRORS, 200: {"content": {"image/png": {}}, "description": "a preview image"}},
)
def get_preview(job_id: str, name: str, tenant: TenantDep, store: StoreDep, storage: StorageDep) -> Response:
    """One preview PNG (the names are in the job's links)."""
    job = _owned(store, job_id, tenant.name)
    if job.status == "succeeded" and name not in job.previews:
        raise not_found("preview")
    return _artifact(store, storage, job_id, tenant.name, f"previews/{name}.png", "image/png")


@router.delete(
    "/{job_id}", response_model=TransferPublic, responses={**ERRORS, 204: {"description": "deleted"}}
)
def delete_transfer(
    job_id: str, tenant: TenantDep, store: StoreDep, storage: StorageDep
) -> Response | TransferPublic:
    """Cancel a queued or running job, or delete a finished one; its files are removed."""
    job = _owned(store, job_id, tenant.name)
    if job.open and store.cancel(job):
        # A running job notices at its next stage and stops; its worker removes anything it writes after this.
        storage.delete_job(tenant.name, job.id)
        log.info("job %s canceled", job.id)
        canceled = store.get(job.id, tenant.name)
        return TransferPublic.from_job(canceled or job)
    store.delete(job)
    storage.delete_job(tenant.name, job.id)
    return Response(status_code=204)
