"""Artifact storage: uploads and results, keyed by tenant and job id.

``Storage`` is the small interface the API and workers use; ``DirectoryStorage`` keeps the files in a
directory that both share (a volume in docker compose). An S3-compatible store can implement the same
five methods (keys ``<tenant>/<job>/<name>`` map onto object keys).
"""

from __future__ import annotations

import os
import re
import shutil
import uuid
from pathlib import Path
from typing import Protocol

_NAME = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*$")


class Storage(Protocol):
    def put(self, tenant: str, job_id: str, name: str, data: bytes) -> None: ...
    def get(self, tenant: str, job_id: str, name: str) -> bytes | None: ...
    def exists(self, tenant: str, job_id: str, name: str) -> bool: ...
    def delete_job(self, tenant: str, job_id: str) -> None: ...
    def check_writable(self) -> None: ...


def _check_name(*parts: str) -> None:
    for part in parts:
        if not _NAME.match(part) or ".." in part.split("/"):
            raise ValueError(f"bad storage key part {part!r}")


class DirectoryStorage:
    """``<root>/<tenant>/<job_id>/<name>``; writes are atomic (a temp file, then rename)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def _path(self, tenant: str, job_id: str, name: str = "") -> Path:
        _check_name(tenant, job_id, *([name] if name else []))
        return self.root / tenant / job_id / name if name else self.root / tenant / job_id

    def put(self, tenant: str, job_id: str, name: str, data: bytes) -> None:
        path = self._path(tenant, job_id, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
        try:
            tmp.write_bytes(data)
            os.replace(tmp, path)
        except OSError:  # a full volume: leave no half-written temp file behind
            tmp.unlink(missing_ok=True)
            raise

    def get(self, tenant: str, job_id: str, name: str) -> bytes | None:
        try:
            return self._path(tenant, job_id, name).read_bytes()
        except FileNotFoundError:
            return None

    def exists(self, tenant: str, job_id: str, name: str) -> bool:
        return self._path(tenant, job_id, name).is_file()

    def delete_job(self, tenant: str, job_id: str) -> None:
        shutil.rmtree(self._path(tenant, job_id), ignore_errors=True)

    def check_writable(self) -> None:
        """Raise OSError unless a file can be written and removed under the root."""
        self.root.mkdir(parents=True, exist_ok=True)
        probe = self.root / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"ok")
        probe.unlink()


def get_storage(settings) -> Storage:
    return DirectoryStorage(settings.storage_dir)
