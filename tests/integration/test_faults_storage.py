"""Artifact storage full or read-only, for real: a small tmpfs mounted over the stack's storage directory,
then remounted read-only, or filled to the last page by a filler file (every new file: ENOSPC).

- a submission gets 503 ``storage_unavailable`` with the reason, and leaves no job behind (no record, no
  files, no open-job slot), and ``/readyz`` says storage is not writable;
- a worker that cannot write its result retries, then fails the job with ``storage_unavailable``: the job
  ends, with its reason, instead of staying "running" or vanishing.

Why a mount: the tests run as root (the set-up needs it), and root writes through ``chmod``; tmpfs is the
one way to get real ENOSPC and EROFS from the kernel. Without the mount privilege the test says so.
"""

from __future__ import annotations

import subprocess

import httpx
import pytest

from tests.integration.stack import sample_files, wait_job

SIZE = "16m"


def _mount(*args: str) -> None:
    proc = subprocess.run(["mount", *args], check=False, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(
            f"these tests mount a tmpfs (root with CAP_SYS_ADMIN): mount {' '.join(args)}: {proc.stderr}"
        )


@pytest.fixture
def volume(stack):
    """The stack's storage directory on a fresh tmpfs: ``volume("ro" | "full" | "rw")`` switches it."""
    path = stack.root / "artifacts"
    path.mkdir(exist_ok=True)
    _mount("-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(path))

    def switch(mode: str) -> None:
        if mode == "ro":
            _mount("-o", "remount,ro", str(path))
        elif mode == "full":  # a filler file takes every free page
            with (path / "filler").open("wb") as fh:
                try:
                    while True:
                        fh.write(b"\0" * 65536)
                        fh.flush()
                except OSError:
                    pass
        else:
            _mount("-o", "remount,rw", str(path))
            (path / "filler").unlink(missing_ok=True)

    try:
        yield switch
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)  # the earlier tests' files are back
        stack.heal()


def _refused(c: httpx.Client, reason: str) -> None:
    before = c.get("/transfer").json()["count"]
    r = c.post("/transfer", files=sample_files(), headers={"Idempotency-Key": f"storage-{reason}"})
    assert r.status_code == 503, r.text
    error = r.json()["error"]
    assert error["code"] == "storage_unavailable" and reason in error["message"], error
    assert int(r.headers["Retry-After"]) > 0
    assert c.get("/transfer").json()["count"] == before  # no record left


@pytest.mark.parametrize(("mode", "reason"), [("ro", "Read-only file system"), ("full", "No space left")])
def test_submit_refused_while_storage_is_unwritable(stack, volume, mode, reason):
    with stack.client("key-c") as c:
        volume(mode)
        _refused(c, reason)
        assert not list((stack.root / "artifacts").glob("tenant-c/*"))  # no files either
        assert stack.redis.client.scard("tmt:tenant:tenant-c:open") == 0  # no open-job slot held
        ready = httpx.get(f"{stack.url}/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["storage"].startswith("not writable")
        assert reason in ready.json()["checks"]["storage"]

        volume("rw")  # back: the same submission (same Idempotency-Key) now makes a job
        r = c.post("/transfer", files=sample_files(), headers={"Idempotency-Key": f"storage-{reason}"})
        assert r.status_code == 202 and "Idempotent-Replayed" not in r.headers
        assert wait_job(c, r.json()["id"], timeout=60)["status"] == "succeeded"
        assert httpx.get(f"{stack.url}/readyz").status_code == 200


def test_worker_that_cannot_write_its_result_fails_the_job_with_its_reason(stack, volume):
    with stack.client("key-c") as c:
        job_id = c.post("/transfer", files=sample_files()).json()["id"]
        wait_job(c, job_id, timeout=60, until=("running",))
        volume("ro")  # the inputs were read; the results cannot be written
        done = wait_job(c, job_id, timeout=60)
        assert done["status"] == "failed" and done["attempts"] == 1, done
        assert done["error"]["code"] == "storage_unavailable"
        assert "result could not be written" in done["error"]["message"]
        assert "3 tries" in done["error"]["message"] and "Read-only file system" in done["error"]["message"]
        assert c.get(f"/transfer/{job_id}/result.glb").status_code == 409
