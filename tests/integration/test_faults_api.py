"""The API process killed (SIGKILL) and restarted while jobs run: the jobs finish on the worker meanwhile,
and clients poll the same URL afterwards and download the results. The API keeps no state of its own."""

from __future__ import annotations

import httpx
import pytest

from tests.conftest import validate_gltf
from tests.integration.stack import sample_files, wait_job


@pytest.fixture
def api_stack(stack):
    yield stack
    stack.heal()


def test_api_restarted_while_jobs_run(api_stack, tmp_path):
    s = api_stack
    with s.client("key-b") as c:
        running = c.post("/transfer", files=sample_files()).json()["id"]
        queued = c.post("/transfer", files=sample_files()).json()["id"]
        wait_job(c, running, timeout=60, until=("running",))
        s.stop_api(kill=True)
        with pytest.raises(httpx.TransportError):
            c.get(f"/transfer/{running}")
        s.start_api()  # the same port: clients keep their URLs
        for job_id in (running, queued):
            done = wait_job(c, job_id, timeout=60)
            assert done["status"] == "succeeded" and done["attempts"] == 1, done
        (tmp_path / "r.glb").write_bytes(c.get(f"/transfer/{queued}/result.glb").content)
        assert validate_gltf(tmp_path / "r.glb")["numErrors"] == 0
        listed = [j["id"] for j in c.get("/transfer").json()["data"]]
        assert {running, queued} <= set(listed)
