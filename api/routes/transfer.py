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

from api.deps import CeleryDep, SettingsDep, StorageDep, StoreDep, TenantDep
from api.errors import ApiError, not_found, unavailable
from api.jobs import TERMINAL, IdempotencyConflict, Job, JobLimitError
from api.queue import TRANSFER_TASK
from api.schemas import ErrorBody, TransferCreate, TransferPublic, TransfersPublic
from api.uploads import check_filename, check_photo, check_shape
from api.webhook import CallbackURLError, check_callback_url

log = logging.getLogger("tmt.api")
router = APIRouter(prefix="/transfer", tags=["transfer"])
ERRORS = {s: {"model": ErrorBody} for s in (400, 401, 404, 409, 413, 415, 422, 429, 503)}
SSE_POLL_S = 0.25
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


def _parse_options(raw: str | None, settings) -> TransferCreate:
    try:
        options = TransferCreate.model_validate_json(raw) if raw else TransferCreate()
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        field = f"options.{where}" if where else "options"
        raise ApiError(422, "invalid_options", f"{field}: {first['msg']}", field) from None
    if options.callback_url is not None:
        try:
            check_callback_url(str(options.callback_url), settings.webhook_allow_private)
        except CallbackURLError as err:
            raise ApiError(422, "callback_url_not_allowed", str(err), "options.callback_url") from None
    return options


def _withdraw(store, storage, job: Job) -> None:
    """Undo a submission that could not be stored or queued: no record, no files, no open-job slot, so no
    queued job waits for inputs or a message that do not exist (and its Idempotency-Key is free again)."""
    try:
        store.delete(job)
    finally:
        storage.delete_job(job.tenant, job.id)


@router.post(
    "",
    status_code=202,
    response_model=TransferPublic,
    responses={**ERRORS, 202: {"description": "queued; Location names the job"}},
)
def submit_transfer(
    request: Request,
    response: Response,
    tenant: TenantDep,
    settings: SettingsDep,
    store: StoreDep,
    storage: StorageDep,
    celery: CeleryDep,
    photo: Annotated[UploadFile, File(description="JPEG, PNG or WebP photo of the exemplar")],
    shape: Annotated[UploadFile, File(description="segmented binary glTF (one node per part)")],
    options: Annotated[
        str | None, Form(description="JSON: category, seed, previews, preview_size, callback_url")
    ] = None,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> TransferPublic:
    """Submit a photo and a shape; the job runs on a worker."""
    length = int(request.headers.get("content-length") or 0)
    if length > 2 * settings.max_upload_bytes + 1_000_000:
        raise ApiError(413, "upload_too_large", "the request is larger than two uploads at the size limit")
    clock = _PhaseClock()
    opts = _parse_options(options, settings)
    check_filename(photo, "photo")
    check_filename(shape, "shape")
    photo_bytes = check_photo(photo, settings.max_upload_bytes, settings.max_image_pixels)
    shape_bytes = check_shape(shape, settings.max_upload_bytes, settings.max_shape_faces)
    clock.lap("checks")

    options_dict = opts.model_dump(mode="json")
    fingerprint = hashlib.sha256(
        hashlib.sha256(photo_bytes).digest()
        + hashlib.sha256(shape_bytes).digest()
        + json.dumps(options_dict, sort_keys=True).encode()
    ).hexdigest()
    inputs = {"photo": (photo.filename or "photo")[:200], "shape": (shape.filename or "shape.glb")[:200]}
    try:
        job, created = store.create(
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
            storage.put(tenant.name, job.id, "input/photo", photo_bytes)
            storage.put(tenant.name, job.id, "input/shape.glb", shape_bytes)
            clock.lap("storage")
        except OSError as err:
            _withdraw(store, storage, job)
            log.warning("storage not writable, job %s withdrawn: %s", job.id, err)
            raise unavailable("storage_unavailable", "the artifact storage", err.strerror) from None
        try:
            celery.send_task(TRANSFER_TASK, args=[job.id], task_id=job.id)
            clock.lap("queue")
        except Exception:
            _withdraw(store, storage, job)
            raise  # the handlers answer 503 queue_unavailable for the broker, 500 for anything else
        log.info("job %s queued for tenant %s", job.id, tenant.name)
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/transfer/{job.id}"
    response.headers["Server-Timing"] = clock.header()
    return TransferPublic.from_job(job)


@router.get("", response_model=TransfersPublic, responses=ERRORS)
def list_transfers(
    tenant: TenantDep,
    store: StoreDep,
    settings: SettingsDep,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
) -> TransfersPublic:
    """List the caller's jobs, newest first."""
    jobs, total = store.list(tenant.name, offset, min(limit, settings.page_size_max))
    return TransfersPublic(
        data=[TransferPublic.from_job(j) for j in jobs], count=total, offset=offset, limit=limit
    )


@router.get("/{job_id}", response_model=TransferPublic, responses=ERRORS)
def get_transfer(job_id: str, tenant: TenantDep, store: StoreDep) -> TransferPublic:
    """A job's status, progress, error and result links."""
    return TransferPublic.from_job(_owned(store, job_id, tenant.name))


@router.get(
    "/{job_id}/events",
    responses={**ERRORS, 200: {"content": {"text/event-stream": {}}, "description": "status events"}},
)
async def transfer_events(
    job_id: str, request: Request, tenant: TenantDep, store: StoreDep
) -> StreamingResponse:
    """A server-sent-events stream of the job's status until it ends."""
    job = await anyio.to_thread.run_sync(_owned, store, job_id, tenant.name)

    async def stream():
        current: Job | None = job
        version, quiet = -1, 0.0
        while current is not None:
            if current.version != version:
                version, quiet = current.version, 0.0
                data = TransferPublic.from_job(current).model_dump_json()
                yield f"id: {version}\nevent: status\ndata: {data}\n\n"
                if current.status in TERMINAL:
                    return
            elif quiet >= SSE_KEEPALIVE_S:
                quiet = 0.0
                yield ": keep-alive\n\n"
            if await request.is_disconnected():
                return
            await asyncio.sleep(SSE_POLL_S)
            quiet += SSE_POLL_S
            current = await anyio.to_thread.run_sync(store.get, job_id, tenant.name)
        yield 'event: gone\ndata: {"status": "deleted"}\n\n'

    headers = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    return StreamingResponse(stream(), media_type="text/event-stream", headers=headers)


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
def get_result(job_id: str, tenant: TenantDep, store: StoreDep, storage: StorageDep) -> Response:
    """The result: the shape with PBR materials, as a binary glTF."""
    return _artifact(store, storage, job_id, tenant.name, "result.glb", "model/gltf-binary")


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
