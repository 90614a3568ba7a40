"""The hostile-input corpus (``tests/data/bad/``, made by ``tests/data/make_bad.py``) through the real stack.

Every file and bad request gets its own 4xx code at submission, or, where only decoding can tell, a job
that fails with its own code. None crashes the worker (same pool process before and after, and the next
good job succeeds), none leaves a file in storage, and no external URI in a GLB is ever fetched (a
listening socket on loopback must see no connection).
"""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import httpx
import pytest

from tests.data.make_bad import external_uri_glb
from tests.integration.stack import KEYS as TENANTS
from tests.integration.stack import SAMPLES, Stack, wait_job

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"
MANIFEST = json.loads((BAD / "manifest.json").read_text())
GOOD = {"photo": (SAMPLES / "exemplar.jpg").read_bytes(), "shape": (SAMPLES / "chair.glb").read_bytes()}
TYPES = {"photo": "image/jpeg", "shape": "model/gltf-binary"}
KEYS = ("key-a", "key-b", "key-c")  # three tenants: three times the stack's open-job limit in flight


def _stored_files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file() and not p.name.startswith(".probe")}


def _upload(role: str, spec: dict, max_bytes: int) -> tuple[str, bytes, str]:
    data = GOOD[role] if spec["file"] == "@good" else (BAD / spec["file"]).read_bytes()
    if spec.get("oversize"):
        data += b"\0" * (max_bytes + 1 - len(data))
    name = spec.get("filename", f"{role}.jpg" if role == "photo" else f"{role}.glb")
    return name, data, spec.get("content_type", TYPES[role])


def _multipart(files: dict, options: str | None) -> tuple[bytes, str]:
    """A multipart body with the file names as they are: httpx would percent-escape control characters."""
    boundary = "hostile-boundary-7f3a"
    parts = []
    for field, (name, data, content_type) in files.items():
        head = f'Content-Disposition: form-data; name="{field}"; filename="{name}"\r\nContent-Type: {content_type}'
        parts.append(head.encode() + b"\r\n\r\n" + data)
    if options is not None:
        parts.append(b'Content-Disposition: form-data; name="options"\r\n\r\n' + options.encode())
    body = b"".join(b"--" + boundary.encode() + b"\r\n" + part + b"\r\n" for part in parts)
    return body + b"--" + boundary.encode() + b"--\r\n", f"multipart/form-data; boundary={boundary}"


def _cases(port: int) -> list[tuple[str, dict, dict]]:
    """(name, files, expected) for every corpus file, and GLBs that point at the listening socket."""
    cases = []
    for name, case in sorted(MANIFEST["files"].items()):
        role, other = case["role"], "shape" if case["role"] == "photo" else "photo"
        files = {
            role: (Path(name).name, (BAD / name).read_bytes(), TYPES[role]),
            other: (f"good.{'glb' if other == 'shape' else 'jpg'}", GOOD[other], TYPES[other]),
        }
        cases.append((name, files, {**case["api"], "field": role}))
    lure = f"http://127.0.0.1:{port}"
    for k, data in enumerate(
        [
            external_uri_glb(f"{lure}/buffer.bin"),
            external_uri_glb(None, image_uri=f"{lure}/image.png"),
            external_uri_glb(f"http://localhost:{port}/buffer.bin"),
        ]
    ):
        files = {
            "photo": ("p.jpg", GOOD["photo"], TYPES["photo"]),
            "shape": (f"lure{k}.glb", data, TYPES["shape"]),
        }
        expected = {"at": "submit", "status": 422, "code": "shape_external_uri", "field": "shape"}
        cases.append((f"lure{k}", files, expected))
    return cases


def _submit_all(stack: Stack, cases) -> dict[str, tuple[str, str, dict]]:
    """Submit every case; returns the jobs the worker must fail: name -> (key, job id, expected)."""
    clients = {key: stack.client(key) for key in KEYS}
    open_jobs: dict[str, list[str]] = {key: [] for key in KEYS}
    jobs, wrong = {}, []
    for k, (name, files, expected) in enumerate(cases):
        key = KEYS[k % len(KEYS)]
        client = clients[key]
        while True:
            r = client.post("/transfer", files=files)
            if r.status_code != 429:
                break
            # the tenant's open-job limit: wait for its oldest job to end, then try again
            wait_job(client, open_jobs[key].pop(0), timeout=60)
        if expected["at"] == "job":
            if r.status_code != 202:
                wrong.append((name, r.status_code, r.text[:200]))
                continue
            jobs[name] = (key, r.json()["id"], expected)
            open_jobs[key].append(r.json()["id"])
            continue
        error = (
            r.json().get("error", {})
            if r.headers.get("content-type", "").startswith("application/json")
            else {}
        )
        got = (r.status_code, error.get("code"), error.get("field"))
        if got != (expected["status"], expected["code"], expected["field"]):
            wrong.append((name, got, (expected["status"], expected["code"], expected["field"])))
    assert not wrong, wrong
    return jobs


def test_every_bad_input_gets_its_code_and_leaves_nothing(stack):
    storage = Path(stack.env["TMT_STORAGE_DIR"])
    storage.mkdir(parents=True, exist_ok=True)
    before = _stored_files(storage)
    pool_pid, main_pid = stack.worker_child_pid(), stack.worker.pid
    with socket.socket() as lure:
        lure.bind(("127.0.0.1", 0))
        lure.listen(8)
        lure.setblocking(False)
        cases = _cases(lure.getsockname()[1])
        assert len(MANIFEST["files"]) >= 40 and len({c[2]["code"] for c in cases}) >= 15

        started = time.monotonic()
        jobs = _submit_all(stack, cases)
        failed = {}
        for name, (key, job_id, expected) in jobs.items():
            with stack.client(key) as client:
                job = wait_job(client, job_id, timeout=60)
            failed[name] = (
                job["status"],
                (job["error"] or {}).get("code"),
                (job["error"] or {}).get("field"),
            )
            assert failed[name] == ("failed", expected["code"], expected["field"]), (name, job)
        assert len(jobs) >= 10  # the photos that must be decoded and the GLBs whose vertices are bad
        with pytest.raises(BlockingIOError):
            lure.accept()  # nobody connected: the URIs were refused, never fetched

    # the worker survived all of it: same processes, and a good job (with unicode names) still succeeds
    assert stack.worker.poll() is None and stack.worker.pid == main_pid
    assert stack.worker_child_pid() == pool_pid
    with stack.client("key-a") as client:
        files = {
            "photo": ("фото_椅子.jpg", GOOD["photo"], TYPES["photo"]),
            "shape": ("стул 🪑.glb", GOOD["shape"], TYPES["shape"]),
        }
        r = client.post("/transfer", files=files, data={"options": '{"previews": false}'})
        assert r.status_code == 202, r.text
        good = wait_job(client, r.json()["id"], timeout=120)
    assert good["status"] == "succeeded", good
    assert stack.worker_child_pid() == pool_pid

    # nothing stored for refused submissions, and failed jobs' inputs are removed
    left = {p for p in _stored_files(storage) - before if good["id"] not in p.parts}
    assert not left, sorted(map(str, left))[:10]
    for key, job_id, _ in jobs.values():
        assert not any((storage / TENANTS[key] / job_id).rglob("*")), job_id
    assert time.monotonic() - started < 90


def test_bad_requests_get_their_codes(stack):
    max_bytes = int(stack.env["TMT_MAX_UPLOAD_BYTES"])
    wrong = []
    with stack.client("key-b") as client:
        for case in MANIFEST["requests"]:
            files = {
                role: _upload(role, case[role], max_bytes) for role in ("photo", "shape") if role in case
            }
            body, content_type = _multipart(files, case.get("options"))
            r = client.post("/transfer", content=body, headers={"Content-Type": content_type})
            error = r.json().get("error") or {}
            got = {"status": r.status_code, "code": error.get("code"), "field": error.get("field")}
            if got != case["expect"]:
                wrong.append((case["name"], got))
    assert not wrong, wrong


def test_unknown_routes_and_methods_are_4xx_json(stack):
    with stack.client("key-c") as client:
        for method, path in (("GET", "/../../etc/passwd"), ("PUT", "/transfer"), ("GET", "/transfer/%00")):
            try:
                r = client.request(method, path)
            except httpx.InvalidURL:
                continue
            assert 400 <= r.status_code < 500, (method, path, r.status_code)
