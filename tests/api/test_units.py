"""The plain modules: settings, storage, job transitions, webhook checks and signatures."""

from __future__ import annotations

import pytest

from api.jobs import JobStore
from api.storage import DirectoryStorage
from api.webhook import CallbackURLError, check_callback_url, sign, verify


def test_settings_refuse_placeholders_outside_development():
    from tmt.settings import Settings, hash_key

    with pytest.raises(ValueError, match="placeholder"):
        Settings(environment="production")
    Settings(environment="production", api_keys={hash_key("real"): "acme"}, webhook_secret="s3cret")
    with pytest.raises(ValueError, match="visibility_timeout"):
        Settings(visibility_timeout_s=10, task_time_limit_s=60)
    with pytest.raises(ValueError, match="tenant"):
        Settings(api_keys={"k": "../etc"})


def test_directory_storage_keys_and_atomic_writes(tmp_path):
    s = DirectoryStorage(tmp_path)
    s.put("t", "j1", "previews/a.png", b"x")
    assert s.get("t", "j1", "previews/a.png") == b"x" and s.exists("t", "j1", "previews/a.png")
    assert s.get("t", "j1", "nope") is None
    with pytest.raises(ValueError):
        s.put("t", "../j", "a", b"")
    s.delete_job("t", "j1")
    assert not (tmp_path / "t" / "j1").exists()
    s.check_writable()


def test_transitions_guard_canceled_and_finished_jobs(redis_server):
    redis_server.client.flushdb()
    store = JobStore(redis_server.client, job_ttl_s=60)
    job, created = store.create("t", options={}, inputs={}, max_open=5)
    assert created and store.count_open("t") == 1
    assert store.start(job) and store.progress(job, "load", 0.05)
    assert store.cancel(job)
    assert not store.progress(job, "segment", 0.1) and not store.succeed(job, [])  # the worker must stop
    assert store.get(job.id).status == "canceled" and store.count_open("t") == 0
    assert store.job_counters() == {"queued": 1, "running": 1, "canceled": 1}
    # a rerun of a running job (its worker died) is allowed; a finished job is not restarted
    job2, _ = store.create("t", options={}, inputs={}, max_open=5)
    assert store.start(job2) and store.start(store.get(job2.id)) and store.get(job2.id).attempts == 2
    assert store.succeed(job2, ["result"]) and not store.start(store.get(job2.id))


def test_expiry_removes_record_and_files(redis_server, tmp_path):
    redis_server.client.flushdb()
    store, storage = JobStore(redis_server.client, job_ttl_s=0), DirectoryStorage(tmp_path)
    job, _ = store.create("t", options={}, inputs={}, max_open=5)
    storage.put("t", job.id, "result.glb", b"glTF")
    store.start(job)
    store.fail(job, "photo_corrupt", "bad")
    assert store.expire_due(storage) == 1
    assert store.get(job.id) is None and not (tmp_path / "t" / job.id).exists() and store.list("t") == ([], 0)


@pytest.mark.parametrize(
    "url",
    [
        "ftp://example.com/x",
        "http://127.0.0.1/x",
        "http://10.1.2.3/",
        "http://[::1]/",
        "http://169.254.169.254/latest",
        "http://user:pw@example.com/",
        "http:///x",
    ],
)
def test_callback_urls_refused(url):
    with pytest.raises(CallbackURLError):
        check_callback_url(url)


def test_private_callback_allowed_by_setting_and_signature():
    assert check_callback_url("http://127.0.0.1:8080/hook", allow_private=True)
    sig = sign("s", "123", b"{}")
    assert sig.startswith("sha256=") and verify("s", "123", b"{}", sig) and not verify("s", "124", b"{}", sig)
