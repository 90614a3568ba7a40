"""The API's JSON: schema families named by role (``TransferCreate`` in, ``TransferPublic`` out)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, HttpUrl

from api.jobs import Job
from tmt.labels import CATEGORIES


class TransferCreate(BaseModel):
    """The ``options`` form field of ``POST /transfer`` (JSON)."""

    model_config = ConfigDict(extra="forbid")

    category: str | None = Field(
        None, description=f"one of {', '.join(CATEGORIES)}; default: from the labels"
    )
    up_axis: Literal["auto", "y", "z"] = Field(
        "auto", description="the shape's up axis: y (glTF's), z (many CAD exports), or auto (from the part names)"
    )
    seed: int = Field(0, ge=0, le=2**31 - 1)
    previews: bool = True
    preview_size: int = Field(256, ge=64, le=1024)
    match_colour: bool = Field(
        True, description="tint each chosen material to the photo's colour; false keeps the library's own colours"
    )
    callback_url: HttpUrl | None = Field(None, description="POSTed the job JSON when it ends (HMAC-signed)")


class Progress(BaseModel):
    stage: str | None = Field(None, description="the last stage finished")
    fraction: float = Field(0.0, ge=0.0, le=1.0)


class ErrorDetail(BaseModel):
    code: str
    message: str
    field: str | None = None


class ErrorBody(BaseModel):
    error: ErrorDetail


class TransferLinks(BaseModel):
    self: str
    events: str
    result: str | None = None
    report: str | None = None
    previews: dict[str, str] = Field(default_factory=dict)


class TransferPublic(BaseModel):
    id: str
    status: str = Field(description="queued, running, succeeded, failed or canceled")
    progress: Progress
    error: ErrorDetail | None = None
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    attempts: int = Field(
        0, description="how many times a worker started it (a killed worker's job runs again)"
    )
    version: int = Field(
        0, description="grows with every change of the record; send it as after_version to wait for the next"
    )
    inputs: dict[str, str] = Field(default_factory=dict)
    options: dict = Field(default_factory=dict)
    links: TransferLinks

    @classmethod
    def from_job(cls, job: Job, base_url: str = "") -> TransferPublic:
        """``base_url`` makes the links absolute (webhook payloads leave the API's own origin)."""
        base = f"{base_url.rstrip('/')}/transfer/{job.id}"
        links = TransferLinks(self=base, events=f"{base}/events")
        if job.status == "succeeded":
            links.result = f"{base}/result.glb"
            links.report = f"{base}/report.json"
            links.previews = {name: f"{base}/previews/{name}.png" for name in job.previews}
        return cls(
            id=job.id,
            status=job.status,
            progress=Progress(stage=job.stage, fraction=job.fraction),
            error=ErrorDetail(**job.error) if job.error else None,
            created_at=_dt(job.created_at),
            updated_at=_dt(job.updated_at),
            started_at=_dt(job.started_at),
            finished_at=_dt(job.finished_at),
            attempts=job.attempts,
            version=job.version,
            inputs=job.inputs,
            options=job.options,
            links=links,
        )


class TransfersPublic(BaseModel):
    data: list[TransferPublic]
    count: int = Field(description="how many jobs the caller has in all")
    offset: int
    limit: int


class Health(BaseModel):
    status: str


class Readiness(BaseModel):
    status: str = Field(description="ready or not_ready")
    checks: dict[str, str] = Field(description="each check: ok, or why not")
    workers: list[dict] = Field(default_factory=list)


def _dt(value: float | None) -> datetime | None:
    return None if value is None else datetime.fromtimestamp(value, UTC)
