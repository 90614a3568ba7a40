"""Tenant isolation, each limit's error code, bad input failing fast, the one error shape, a 500."""

from __future__ import annotations

import io
import json

import trimesh
from PIL import Image

from tests.integration.stack import SAMPLES, sample_files, wait_job

PHOTO = (SAMPLES / "exemplar.jpg").read_bytes()
SHAPE = (SAMPLES / "chair.glb").read_bytes()


def _is_error(response, status: int, code: str, field: str | None = "?") -> dict:
    assert response.status_code == status, response.text
    body = response.json()
    assert set(body) == {"error"} and set(body["error"]) == {"code", "message", "field"}, body
    assert body["error"]["code"] == code, body
    if field != "?":
        assert body["error"]["field"] == field, body
    assert "Traceback" not in response.text
    return body["error"]


def test_another_tenants_job_is_a_404_on_every_route(stack):
    with stack.client("key-a") as a, stack.client("key-b") as b:
        job = a.post("/transfer", files=sample_files()).json()
        done = wait_job(a, job["id"])
        preview = next(iter(done["links"]["previews"]))
        base = f"/transfer/{job['id']}"
        for path in ("", "/events", "/result.glb", "/report.json", f"/previews/{preview}.png"):
            _is_error(b.get(base + path), 404, "not_found")
            assert a.get(base + path).status_code == 200
        _is_error(b.delete(base), 404, "not_found")
        assert job["id"] not in [j["id"] for j in b.get("/transfer", params={"limit": 100}).json()["data"]]
        assert a.get(base).json()["status"] == "succeeded"  # b's DELETE did nothing


def test_upload_size_limit(stack):
    with stack.client("key-a") as c:
        big = PHOTO + b"\0" * 2_000_001
        r = c.post(
            "/transfer",
            files={"photo": ("big.jpg", big, "image/jpeg"), "shape": ("c.glb", SHAPE, "model/gltf-binary")},
        )
        _is_error(r, 413, "upload_too_large", "photo")


def test_image_pixels_limit(stack):
    buf = io.BytesIO()
    Image.new("RGB", (2100, 2000), (200, 200, 200)).save(buf, format="PNG")  # 4.2 MP > 4 MP, a small file
    with stack.client("key-a") as c:
        r = c.post(
            "/transfer",
            files={
                "photo": ("huge.png", buf.getvalue(), "image/png"),
                "shape": ("c.glb", SHAPE, "model/gltf-binary"),
            },
        )
        _is_error(r, 422, "photo_too_many_pixels", "photo")


def test_shape_faces_limit_is_refused_at_submission(stack, tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20480 faces > 15000
    scene = trimesh.Scene()
    scene.add_geometry(sphere, node_name="seat", geom_name="seat")
    data = scene.export(file_type="glb")
    with stack.client("key-a") as c:
        r = c.post(
            "/transfer",
            files={"photo": ("p.jpg", PHOTO, "image/jpeg"), "shape": ("ball.glb", data, "model/gltf-binary")},
        )
        # counted from the accessors by the API's structure check (check_glb), before any job exists
        error = _is_error(r, 422, "shape_too_many_faces", "shape")
        assert "15000" in error["message"]


def test_open_jobs_per_tenant_limit(stack):
    with stack.client("key-c") as c:
        jobs = [c.post("/transfer", files=sample_files()) for _ in range(3)]
        assert [r.status_code for r in jobs] == [202, 202, 202]
        r = c.post("/transfer", files=sample_files())
        _is_error(r, 429, "too_many_open_jobs", None)
        assert r.headers["Retry-After"]
        for job in jobs:
            c.delete(f"/transfer/{job.json()['id']}")
        assert c.post("/transfer", files=sample_files()).status_code == 202  # canceling frees the slots


def test_bad_input_at_the_api_is_a_4xx(stack):
    with stack.client("key-a") as c:
        glb = ("c.glb", SHAPE, "model/gltf-binary")
        _is_error(
            c.post("/transfer", files={"photo": ("p.txt", b"hello", "text/plain"), "shape": glb}),
            415,
            "photo_unsupported_type",
            "photo",
        )
        _is_error(
            c.post("/transfer", files={"photo": ("p.jpg", b"", "image/jpeg"), "shape": glb}),
            422,
            "photo_empty",
            "photo",
        )
        _is_error(
            c.post("/transfer", files={"photo": ("p.jpg", b"GIF89a....", "image/jpeg"), "shape": glb}),
            415,
            "photo_unsupported_format",
            "photo",
        )
        _is_error(
            c.post(
                "/transfer",
                files={
                    "photo": ("p.jpg", PHOTO, "image/jpeg"),
                    "shape": ("s.obj", b"v 0 0 0", "application/octet-stream"),
                },
            ),
            415,
            "shape_not_glb",
            "shape",
        )
        _is_error(
            c.post("/transfer", files={"photo": ("p.jpg", PHOTO, "image/jpeg")}),
            422,
            "invalid_request",
            "shape",
        )
        _is_error(
            c.post("/transfer", files=sample_files(), data={"options": '{"seed": -1}'}),
            422,
            "invalid_options",
            "options.seed",
        )
        _is_error(
            c.post("/transfer", files=sample_files(), data={"options": "{not json"}), 422, "invalid_options"
        )
        _is_error(
            c.post(
                "/transfer", files=sample_files(), data={"options": json.dumps({"callback_url": "ftp://x"})}
            ),
            422,
            "invalid_options",
            "options.callback_url",
        )


def test_bad_input_in_the_worker_fails_at_once_with_its_code(stack):
    corrupt_photo = PHOTO[:200] + bytes(range(256)) * 20  # a JPEG header, then garbage
    # a sound GLB structure (the API passes it) whose vertices are NaN: only reading them tells
    nan_shape = (SAMPLES.parent / "tests" / "data" / "bad" / "shapes" / "nan_vertices.glb").read_bytes()
    with stack.client("key-a") as c:
        a = c.post(
            "/transfer",
            files={
                "photo": ("bad.jpg", corrupt_photo, "image/jpeg"),
                "shape": ("c.glb", SHAPE, "model/gltf-binary"),
            },
        )
        b = c.post(
            "/transfer",
            files={
                "photo": ("p.jpg", PHOTO, "image/jpeg"),
                "shape": ("bad.glb", nan_shape, "model/gltf-binary"),
            },
        )
        k = c.post("/transfer", files=sample_files(), data={"options": '{"category": "sofa"}'})
        for r, code, field in (
            (a, "photo_corrupt", "photo"),
            (b, "shape_non_finite", "shape"),
            (k, "category_unknown", "options.category"),
        ):
            assert r.status_code == 202, r.text
            job = wait_job(c, r.json()["id"])
            assert job["status"] == "failed" and job["error"]["code"] == code, job
            assert job["error"]["field"] == field and job["error"]["message"]
            assert job["attempts"] == 1  # never retried


def test_errors_share_one_shape(stack):
    with stack.client("nope") as bad, stack.client("key-a") as c:
        _is_error(bad.get("/transfer"), 401, "invalid_api_key")
        r = c.get("/transfer", headers={"Authorization": ""})
        _is_error(r, 401, "unauthorized")
        _is_error(c.get("/transfer/does-not-exist"), 404, "not_found")
        _is_error(c.get("/no/such/route"), 404, "not_found")
        _is_error(c.put("/transfer"), 405, "method_not_allowed")
        _is_error(c.get("/transfer", params={"limit": 0}), 422, "invalid_request", "limit")


def test_an_unexpected_fault_is_a_500_with_a_request_id(stack):
    # A record the API cannot read (as a bug or a bad migration would leave it).
    stack.redis.client.hset(
        "tmt:job:broken",
        mapping={"id": "broken", "tenant": "tenant-a", "status": "queued", "created_at": "not-a-time"},
    )
    with stack.client("key-a") as c:
        r = c.get("/transfer/broken")
        error = _is_error(r, 500, "internal_error", None)
        rid = r.headers["X-Request-ID"]
        assert rid in error["message"]
    assert rid in stack.api_log.read_text()  # the traceback is in the log, under the same id
    stack.redis.client.delete("tmt:job:broken")
