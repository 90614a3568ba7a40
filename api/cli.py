"""``tmt serve`` (the API), ``tmt submit`` (one job over HTTP) and ``tmt batch`` (a manifest of jobs).

``submit`` and ``batch`` are plain HTTP clients (httpx): they need only the API's URL and a key.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from tmt.cli_args import positive_int

TERMINAL = ("succeeded", "failed", "canceled")
_SHAPE_TYPE = "model/gltf-binary"
_PHOTO_TYPES = {".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".png": "image/png", ".webp": "image/webp"}


# -- tmt serve
def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from tmt.settings import get_settings

    settings = get_settings()  # validated now: a bad setting stops the server before it listens
    import logging

    logging.basicConfig(level=settings.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    print(
        f"serving on http://{args.host}:{args.port} (redis {settings.redis_url}, storage {settings.storage_dir})",
        file=sys.stderr,
    )
    uvicorn.run(
        "api.main:app_from_env",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
        loop=args.loop,
        http=args.http,
        proxy_headers=True,
    )
    return 0


# -- the client
class ApiClient:
    def __init__(self, api: str, key: str, timeout: float = 60.0) -> None:
        import httpx

        self.http = httpx.Client(
            base_url=api.rstrip("/"), headers={"Authorization": f"Bearer {key}"}, timeout=timeout
        )

    def submit(
        self, photo: Path, shape: Path, options: dict | None = None, idempotency_key: str | None = None
    ):
        files = {
            "photo": (
                photo.name,
                photo.read_bytes(),
                _PHOTO_TYPES.get(photo.suffix.lower(), "application/octet-stream"),
            ),
            "shape": (shape.name, shape.read_bytes(), _SHAPE_TYPE),
        }
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        data = {"options": json.dumps(options)} if options else {}
        return self.http.post("/transfer", files=files, data=data, headers=headers)

    def get(self, job_id: str, **params) -> dict:
        response = self.http.get(f"/transfer/{job_id}", params=params)
        response.raise_for_status()
        return response.json()

    def wait(self, job_id: str, on_progress=None, long_poll_s: float = 10.0, timeout_s: float = 3600) -> dict:
        """Long-polls: each request is answered at the job's next change (a stage, its end), so progress
        shows as it happens at a request per change, not one a second."""
        deadline = time.monotonic() + timeout_s
        version = None  # the first request answers at once, with the job as it is
        while True:
            remaining = deadline - time.monotonic()
            params = {}
            if version is not None:
                params = {"wait": round(max(0.0, min(long_poll_s, remaining)), 1), "after_version": version}
            job = self.get(job_id, **params)
            version = job.get("version")
            if on_progress:
                on_progress(job)
            if job["status"] in TERMINAL:
                return job
            if time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {job['status']} after {timeout_s:.0f} s")

    def download(self, path: str, out: Path) -> Path:
        response = self.http.get(path)
        response.raise_for_status()
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".part")
        tmp.write_bytes(response.content)
        tmp.replace(out)
        return out


def _error_text(response) -> str:
    try:
        err = response.json()["error"]
        return f"{err['message']} [{err['code']}]"
    except (ValueError, KeyError, TypeError):  # not our error JSON
        return f"HTTP {response.status_code}"


def _bar(job: dict, width: int = 30) -> str:
    fraction = job["progress"]["fraction"] or 0.0
    filled = round(fraction * width)
    return f"[{'#' * filled}{'.' * (width - filled)}] {fraction * 100:5.1f}% {job['status']:9s} {job['progress']['stage'] or ''}"


def download_results(
    client: ApiClient, job: dict, out: Path, report: Path | None, previews: Path | None
) -> list[Path]:
    links = job["links"]
    written = [client.download(links["result"], out)]
    if report:
        written.append(client.download(links["report"], report))
    if previews:
        for name, link in links["previews"].items():
            written.append(client.download(link, previews / f"{name}.png"))
    return written


# -- tmt submit
def _submit(args: argparse.Namespace) -> int:
    client = ApiClient(args.api, args.key)
    options = {
        k: v
        for k, v in {"category": args.category, "seed": args.seed, "callback_url": args.callback}.items()
        if v is not None
    }
    response = client.submit(args.photo, args.shape, options, args.idempotency_key)
    if response.status_code != 202:
        print(f"error: {_error_text(response)}", file=sys.stderr)
        return 2 if response.status_code < 500 else 1
    job = response.json()
    print(f"submitted {job['id']} ({args.api.rstrip('/')}{response.headers['Location']})", file=sys.stderr)
    if not (args.wait or args.out):
        print(job["id"])
        return 0
    tty = sys.stderr.isatty()

    def show(j: dict) -> None:
        print(("\r" if tty else "") + _bar(j), end="" if tty else "\n", file=sys.stderr, flush=True)

    job = client.wait(job["id"], show)
    if tty:
        print(file=sys.stderr)
    if job["status"] != "succeeded":
        err = job.get("error") or {}
        print(
            f"error: job {job['status']}: {err.get('message', '')} [{err.get('code', job['status'])}]",
            file=sys.stderr,
        )
        return 2 if err.get("code", "").startswith(("photo_", "shape_", "category_")) else 1
    if args.out:
        for path in download_results(client, job, args.out, args.report, args.previews):
            print(f"wrote {path}")
    return 0


# -- tmt batch
def _row_id(row: dict, index: int) -> str:
    given = (row.get("id") or "").strip()
    if given:
        return "".join(c if c.isalnum() or c in "-_." else "_" for c in given)
    return f"row{index:05d}"


class _Interrupted(Exception):
    """The batch was interrupted while a row waited for its job."""


def run_batch(
    manifest: Path, client: ApiClient, out: Path, concurrency: int = 4, poll_s: float = 1.0
) -> dict:
    """Submit each (photo, shape) row, wait, download; rows whose result exists are skipped (resumable).

    The manifest is CSV with a header: ``photo,shape`` and optional ``id``, ``category``, ``seed``; relative
    paths are relative to the manifest. Each row's submission carries an Idempotency-Key made from its
    files and options, so an interrupted batch re-attaches to the jobs it had submitted. Ctrl-C (SIGINT)
    stops it at once: rows in flight stop waiting (their jobs run on), the summary counts them as
    ``interrupted``, and the same command resumes.
    """
    with manifest.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    out.mkdir(parents=True, exist_ok=True)
    base = manifest.parent
    lock = threading.Lock()
    summary = {"rows": len(rows), "succeeded": 0, "skipped": 0, "failed": 0, "interrupted": 0, "failures": []}
    done_count = [0]
    stop = threading.Event()  # Ctrl-C: rows in flight stop waiting, the rest are not started

    def check_stop(_job: dict) -> None:
        if stop.is_set():
            raise _Interrupted

    def one(index: int, row: dict) -> tuple[str, str, str]:
        rid = _row_id(row, index)
        target = out / rid
        if (target / "result.glb").is_file():
            return rid, "skipped", ""
        if stop.is_set():
            return rid, "interrupted", ""
        photo, shape = base / row["photo"].strip(), base / row["shape"].strip()
        options = {}
        if (row.get("category") or "").strip():
            options["category"] = row["category"].strip()
        if (row.get("seed") or "").strip():
            options["seed"] = int(row["seed"])
        try:
            digest = hashlib.sha256(
                photo.read_bytes() + b"\0" + shape.read_bytes() + json.dumps(options, sort_keys=True).encode()
            ).hexdigest()[:32]
        except OSError as err:
            return rid, "failed", f"cannot read the inputs: {err}"
        unavailable = 0
        while True:
            response = client.submit(photo, shape, options, idempotency_key=f"batch-{digest}")
            # 429: the tenant's open-jobs limit, wait for a slot; 503: Redis or storage away for a moment
            # (a dozen tries, about a minute, then the row fails with the API's reason)
            unavailable += response.status_code == 503
            if response.status_code == 429 or (response.status_code == 503 and unavailable <= 12):
                if stop.wait(float(response.headers.get("Retry-After", 5))):
                    return rid, "interrupted", ""
                continue
            break
        if (
            response.status_code == 202
            and response.headers.get("Idempotent-Replayed")
            and (response.json()["status"] in ("failed", "canceled"))
        ):  # an earlier run's job ended badly: try the row again rather than replay its failure
            response = client.submit(
                photo, shape, options, idempotency_key=f"batch-{digest}-{time.time_ns()}"
            )
        if response.status_code != 202:
            return rid, "failed", _error_text(response)
        try:
            # Waits of at most poll_s: Ctrl-C is noticed within that, and a row ends the moment its job does.
            job = client.wait(response.json()["id"], on_progress=check_stop, long_poll_s=poll_s)
        except _Interrupted:  # the job runs on; a re-run re-attaches to it by its Idempotency-Key
            return rid, "interrupted", ""
        if job["status"] != "succeeded":
            err = job.get("error") or {}
            return rid, "failed", f"{err.get('message', job['status'])} [{err.get('code', job['status'])}]"
        download_results(client, job, target / "result.glb", target / "report.json", None)
        return rid, "succeeded", ""

    def record(rid: str, status: str, why: str) -> None:
        with lock:
            summary[status] += 1
            done_count[0] += 1
            if why:
                summary["failures"].append({"id": rid, "reason": why})
            if status != "interrupted":
                print(
                    f"[{done_count[0]}/{len(rows)}] {rid}: {status}{(' - ' + why) if why else ''}",
                    file=sys.stderr,
                )

    def settle(future) -> None:
        try:
            record(*future.result())
        except Exception as err:  # noqa: BLE001  (a fault on one row must not stop the batch)
            record("?", "failed", f"{type(err).__name__}: {err}")

    pool = ThreadPoolExecutor(max_workers=concurrency)
    futures = [pool.submit(one, i, row) for i, row in enumerate(rows, start=1)]
    pending = set(futures)
    try:
        for future in as_completed(futures):
            pending.discard(future)
            settle(future)
    except KeyboardInterrupt:
        stop.set()
        pool.shutdown(wait=True, cancel_futures=True)
        for future in pending:
            if future.cancelled():
                summary["interrupted"] += 1
            else:
                settle(future)
        print(
            f"interrupted: re-run the same command to resume ({summary['interrupted']} rows left)",
            file=sys.stderr,
        )
    pool.shutdown(wait=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _batch(args: argparse.Namespace) -> int:
    # Ctrl-C (SIGINT) stops the batch resumably even when it was started with SIGINT ignored, as a shell
    # script's background job is: Python then installs no KeyboardInterrupt of its own.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    summary = run_batch(args.manifest, ApiClient(args.api, args.key), args.out, args.concurrency)
    print(
        f"{summary['rows']} rows: {summary['succeeded']} succeeded, {summary['skipped']} skipped (done before), "
        f"{summary['failed']} failed; summary in {args.out / 'summary.json'}"
    )
    if summary["interrupted"]:
        return 130  # as a shell reports Ctrl-C
    return 0 if summary["failed"] == 0 else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="run the HTTP API (settings from TMT_*)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=positive_int, default=1, help="uvicorn processes")
    p.add_argument("--log-level", default="info")
    p.add_argument(
        "--loop", choices=["auto", "asyncio", "uvloop"], default="auto", help="event loop (auto: uvloop)"
    )
    p.add_argument(
        "--http", choices=["auto", "h11", "httptools"], default="auto", help="HTTP parser (auto: httptools)"
    )
    p.set_defaults(func=_serve)

    p = subparsers.add_parser("submit", help="submit one transfer to the API, optionally wait and download")
    p.add_argument("--api", required=True, help="the API's base URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--key", required=True, help="API key")
    p.add_argument("--photo", type=Path, required=True)
    p.add_argument("--shape", type=Path, required=True)
    p.add_argument("--wait", action="store_true", help="poll with a progress bar until the job ends")
    p.add_argument("--out", type=Path, default=None, help="download the result GLB here (implies --wait)")
    p.add_argument("--report", type=Path, default=None, help="with --out: also download the report")
    p.add_argument("--previews", type=Path, default=None, help="with --out: also download the previews here")
    p.add_argument("--category", default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--callback", default=None, help="webhook URL for the job's completion")
    p.add_argument("--idempotency-key", default=None)
    p.set_defaults(func=_submit)

    p = subparsers.add_parser("batch", help="run a CSV manifest of (photo, shape) pairs through the API")
    p.add_argument("manifest", type=Path, help="CSV with columns photo,shape[,id,category,seed]")
    p.add_argument("--api", required=True)
    p.add_argument("--key", required=True)
    p.add_argument(
        "--out", type=Path, required=True, help="one folder per row; re-running skips finished rows"
    )
    p.add_argument("--concurrency", type=positive_int, default=4, help="jobs in flight at once")
    p.set_defaults(func=_batch)
