"""The service's settings (API and workers read the same ones): environment variables ``TMT_*`` or ``.env``.

One typed ``Settings`` validated at start-up. Outside development the placeholder API key and webhook
secret are refused, so a deployment cannot run with the values from the README.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

REPO = Path(__file__).resolve().parents[1]
PLACEHOLDER_KEY = "dev-key"
PLACEHOLDER_SECRET = "changethis"
_TENANT = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TMT_", env_file=".env", extra="ignore")

    environment: Literal["development", "production"] = "development"
    log_level: str = "INFO"

    # Redis: broker (db in the URL) and job store.
    redis_url: str = "redis://127.0.0.1:6379/0"
    queue: str = "transfer"
    # Artifact storage: a directory shared by the API and the workers.
    storage_dir: Path = REPO / "out" / "artifacts"
    # Models for the workers (None: services.models' default, models/).
    models_dir: Path | None = None
    node_modules_dir: Path = REPO / "node_modules"

    # API key -> tenant, as JSON: TMT_API_KEYS='{"k1": "acme", "k2": "globex"}'.
    api_keys: dict[str, str] = Field(default_factory=lambda: {PLACEHOLDER_KEY: "dev"})

    # Limits, each with its own error code.
    max_upload_bytes: int = 25_000_000  # per file: upload_too_large (413)
    max_image_pixels: int = 40_000_000  # photo_too_many_pixels (422)
    max_shape_faces: int = 500_000  # shape_too_many_faces (the job fails with it)
    max_open_jobs: int = 20  # queued + running per tenant: too_many_open_jobs (429)
    page_size_max: int = 100

    # Job lifecycle.
    job_ttl_s: int = 7 * 24 * 3600  # finished jobs (and their files) expire after this
    sweep_interval_s: float = 60.0
    task_soft_time_limit_s: int = 600
    task_time_limit_s: int = 660
    # Redis redelivers an unacknowledged job after this: above the hard time limit, so a slow job is never
    # run twice, and short enough that a killed worker's job comes back soon.
    visibility_timeout_s: int = 900
    unacked_restore_interval_s: float = 10.0
    worker_heartbeat_s: float = 10.0
    # Test hook (development only): sleep after each stage so tests can interrupt a running job.
    stage_delay_s: float = 0.0

    # Webhooks.
    # The API's address as clients reach it: webhook payloads carry absolute links with it ("" = relative).
    public_url: str = ""
    webhook_secret: str = PLACEHOLDER_SECRET
    webhook_allow_private: bool = False  # loopback / private / link-local callback URLs
    webhook_timeout_s: float = 10.0
    webhook_retries: int = 5
    webhook_backoff_s: float = 2.0  # doubles each retry

    @model_validator(mode="after")
    def _check(self) -> Settings:
        if self.environment != "development":
            if PLACEHOLDER_KEY in self.api_keys:
                raise ValueError(f"TMT_API_KEYS still holds the placeholder key {PLACEHOLDER_KEY!r}")
            if self.webhook_secret == PLACEHOLDER_SECRET:
                raise ValueError("TMT_WEBHOOK_SECRET is the placeholder; set a secret")
            if self.stage_delay_s:
                raise ValueError("TMT_STAGE_DELAY_S is a test hook; it is refused outside development")
        for tenant in self.api_keys.values():
            if not _TENANT.match(tenant):
                raise ValueError(f"tenant name {tenant!r} must match {_TENANT.pattern}")
        if not self.visibility_timeout_s > self.task_time_limit_s >= self.task_soft_time_limit_s:
            raise ValueError("need visibility_timeout_s > task_time_limit_s >= task_soft_time_limit_s")
        return self


@lru_cache
def get_settings() -> Settings:
    return Settings()
