"""Submit -> poll -> download over real HTTP, a real queue and a real worker; SSE; idempotency; cancel."""

from __future__ import annotations

import json
import struct

from tests.conftest import default_materials, validate_gltf
from tests.integration.stack import sample_files, wait_job


def test_submit_poll_download(stack, tmp_path):
    with stack.client("key-a") as c:
        r = c.post("/transfer", files=sample_files(), data={"options": json.dumps({"seed": 3})})
        assert r.status_code == 202, r.text
        job = r.json()
        assert r.headers["Location"] == f"/transfer/{job['id']}"
        assert job["status"] == "queued" and job["links"]["self"] == f"/transfer/{job['id']}"
        assert job["options"]["seed"] == 3 and job["inputs"] == {
            "photo": "exemplar.jpg",
            "shape": "chair.glb",
        }

        done = wait_job(c, job["id"])
        assert done["status"] == "succeeded", done
        stages = [stage for status, stage in done["_seen"] if status == "running" and stage]
        assert len(stages) >= 3, done["_seen"]  # polling clients see the stages move
        assert done["progress"] == {"stage": "previews", "fraction": 1.0}
        assert done["started_at"] and done["finished_at"] and done["attempts"] == 1 and done["error"] is None

        glb = c.get(done["links"]["result"])
        assert glb.status_code == 200 and glb.headers["content-type"] == "model/gltf-binary"
        assert glb.content[:4] == b"glTF" and struct.unpack_from("<I", glb.content, 8)[0] == len(glb.content)
        (tmp_path / "result.glb").write_bytes(glb.content)
        report = validate_gltf(tmp_path / "result.glb")
        assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]

        rep = c.get(done["links"]["report"]).json()
        assert rep["category"] == "chair" and len(rep["parts"]) == 8
        assert {"material_id", "material_name", "alternatives"} <= rep["parts"][0].keys()
        alternative = rep["parts"][0]["alternatives"][0]
        assert {"material_id", "material_name", "category", "score"} <= alternative.keys()
        # The user's picks baked in: the part's alternative becomes its default material in the file.
        part, alt = rep["parts"][0]["name"], rep["parts"][0]["alternatives"][0]["material_name"]
        baked = c.get(done["links"]["result"], params={"variant": f"{part}: {alt}"})
        assert baked.status_code == 200, baked.text
        (tmp_path / "baked.glb").write_bytes(baked.content)
        report = validate_gltf(tmp_path / "baked.glb")
        assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
        assert default_materials(baked.content) == {**default_materials(glb.content), part: alt}
        bad = c.get(done["links"]["result"], params={"variant": "seat: velvet from nowhere"})
        assert bad.status_code == 422 and bad.json()["error"]["code"] == "unknown_variant"
        assert "velvet from nowhere" in bad.json()["error"]["message"]

        assert set(done["links"]["previews"]) >= {"result", "comparison"}
        sizes = {}
        for name, link in done["links"]["previews"].items():
            png = c.get(link)
            assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
            sizes[name] = struct.unpack(">II", png.content[16:24])  # IHDR: width, height
        # preview_size defaults to 256 (the page test asks for 512)
        assert sizes["result"] == (256, 256) and sizes["comparison"] == (512, 256), sizes
        assert c.get(f"/transfer/{job['id']}/previews/nope.png").status_code == 404

        listed = c.get("/transfer", params={"limit": 5}).json()
        assert listed["data"][0]["id"] == job["id"] and listed["count"] >= 1


def test_events_stream_until_the_job_ends(stack):
    with stack.client("key-a") as c:
        job = c.post("/transfer", files=sample_files()).json()
        events = []
        with c.stream("GET", f"/transfer/{job['id']}/events", timeout=60) as r:
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
            for line in r.iter_lines():
                if line.startswith("data: "):
                    events.append(json.loads(line[6:]))
        # The server closed the stream after the terminal event.
        assert events[-1]["status"] == "succeeded"
        statuses = [e["status"] for e in events]
        assert "running" in statuses
        fractions = [e["progress"]["fraction"] for e in events]
        assert fractions == sorted(fractions) and len(set(fractions)) >= 3


def test_idempotent_resubmission(stack):
    with stack.client("key-b") as c:
        headers = {"Idempotency-Key": "order-42"}
        first = c.post("/transfer", files=sample_files(), headers=headers)
        again = c.post("/transfer", files=sample_files(), headers=headers)
        assert first.status_code == again.status_code == 202
        assert first.json()["id"] == again.json()["id"] and again.headers["Idempotent-Replayed"] == "true"
        other = c.post("/transfer", files=sample_files(), headers=headers, data={"options": '{"seed": 9}'})
        assert other.status_code == 409 and other.json()["error"]["code"] == "idempotency_key_reused"
        ids = [j["id"] for j in c.get("/transfer", params={"limit": 100}).json()["data"]]
        assert ids.count(first.json()["id"]) == 1
        assert wait_job(c, first.json()["id"])["status"] == "succeeded"


def test_cancel_a_queued_and_a_running_job(stack):
    with stack.client("key-b") as c:
        running = c.post("/transfer", files=sample_files()).json()
        queued = c.post("/transfer", files=sample_files()).json()
        # concurrency 1, prefetch 1: the second job waits in the queue while the first runs
        r = c.delete(f"/transfer/{queued['id']}")
        assert r.status_code == 200 and r.json()["status"] == "canceled"
        wait_job(c, running["id"], until=("running",))
        r = c.delete(f"/transfer/{running['id']}")
        assert r.status_code == 200 and r.json()["status"] == "canceled"
        # the worker stops at its next stage and leaves no files; the queued one is skipped when reached
        after = c.post("/transfer", files=sample_files()).json()
        assert wait_job(c, after["id"])["status"] == "succeeded"
        for job in (queued, running):
            got = c.get(f"/transfer/{job['id']}").json()
            assert got["status"] == "canceled" and got["links"]["result"] is None
            assert c.get(f"/transfer/{job['id']}/result.glb").json()["error"]["code"] == "result_not_ready"
            assert not (stack.root / "artifacts" / "tenant-b" / job["id"]).exists()
        # deleting a finished job removes it
        assert c.delete(f"/transfer/{after['id']}").status_code == 204
        assert c.get(f"/transfer/{after['id']}").status_code == 404
