"""``tmt worker``: a Celery worker for the transfer queue (scale out with more processes or machines)."""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys

from tmt.cli_args import positive_int


def preflight_models(models_dir) -> tuple[dict[str, str] | None, str | None]:
    """Load every model in a throw-away child process: (hashes, None) or (None, the ModelError's message).

    A forked child keeps onnxruntime out of the parent, whose pool processes fork from it later.
    """
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read_end)
        code, out = 0, {}
        try:
            from services.pipeline import TransferPipeline

            pipeline = TransferPipeline(models_dir=models_dir)
            pipeline.load_models()
            out = {"models": pipeline.model_hashes}
        except Exception as err:  # noqa: BLE001  (ModelError, or anything else that stops the worker)
            from services.models import ModelError

            kind = "" if isinstance(err, ModelError) else f"{type(err).__name__}: "
            out, code = {"error": f"{kind}{err}"}, 1
        os.write(write_end, json.dumps(out).encode())
        os._exit(code)
    os.close(write_end)
    chunks = []
    while chunk := os.read(read_end, 65536):
        chunks.append(chunk)
    os.close(read_end)
    os.waitpid(pid, 0)
    try:
        out = json.loads(b"".join(chunks) or b"{}")
    except ValueError:
        out = {}
    if "models" in out:
        return out["models"], None
    return None, out.get("error", "the model check crashed")


def _worker(args: argparse.Namespace) -> int:
    from tmt.settings import get_settings

    settings = get_settings()
    models, error = preflight_models(settings.models_dir)
    if error:
        import redis

        from api.jobs import connect, set_worker_error

        try:
            set_worker_error(connect(settings.redis_url), f"{socket.gethostname()}: {error}")
        except redis.RedisError:  # Redis down as well: the message below is all we can do
            print("(Redis is unreachable too: /readyz cannot be told)", file=sys.stderr)
        print(f"model error: {error}", file=sys.stderr)
        print("the worker refuses to start without its models", file=sys.stderr)
        return 2  # like `tmt transfer` on bad input: a fault of what it was given, not of the worker
    print(f"worker: models ok ({', '.join(sorted(models))}); queue {settings.queue}", file=sys.stderr)
    from worker.celery_app import celery_app

    argv = [
        "worker",
        f"--loglevel={args.loglevel}",
        f"--concurrency={args.concurrency}",
        f"--queues={settings.queue}",
        # Neither is needed with Redis as the job store; without them a worker is ready in about 0.5 s.
        "--without-gossip",
        "--without-mingle",
        "--without-heartbeat",
    ]
    if args.hostname:
        argv.append(f"--hostname={args.hostname}")
    celery_app.worker_main(argv)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("worker", help="run a transfer worker (Celery on Redis, settings from TMT_*)")
    p.add_argument(
        "--concurrency", type=positive_int, default=1, help="pool processes (each loads the models)"
    )
    p.add_argument("--loglevel", default="INFO")
    p.add_argument("--hostname", default=None, help="Celery node name (default celery@<host>)")
    p.set_defaults(func=_worker)
