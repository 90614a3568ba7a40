"""``tmt bench``: commands that measure and print figures, and write them as JSON."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tmt.labels import CATEGORIES


def _write(path: str, figures: dict) -> None:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(figures, indent=2))
    print(f"wrote {target}")


def _percentiles(samples: list[float]) -> dict:
    arr = np.asarray(samples) * 1000.0
    return {"p50_ms": round(float(np.median(arr)), 2), "p95_ms": round(float(np.percentile(arr, 95)), 2)}


def _bench_shapes(args: argparse.Namespace) -> int:
    from tmt.shapes import generate_shape, write_glb

    figures: dict = {"count_per_category": args.count}
    for category in CATEGORIES:
        faces, started = [], time.perf_counter()
        for k in range(args.count):
            shape = generate_shape(category, seed=1000 + k)
            write_glb(shape, Path(args.tmp) / f"bench_{category}.glb")
            faces.append(shape.face_count())
        elapsed = time.perf_counter() - started
        figures[category] = {
            "shapes_per_second": round(args.count / elapsed, 2),
            "mean_faces": int(np.mean(faces)),
        }
        print(f"{category:6s} {args.count / elapsed:7.2f} shapes/s (generate + write GLB), mean {np.mean(faces):.0f} faces")
    _write(args.json, figures)
    return 0


def _bench_render(args: argparse.Namespace) -> int:
    from tmt.data.assign import assign_materials
    from tmt.labels import vocabulary
    from tmt.materials import load_library
    from tmt.render.camera import sample_camera
    from tmt.render.lights import sample_rig
    from tmt.render.renderer import RenderPart, ShapeRenderer
    from tmt.shapes import generate_shape

    library = load_library()
    rng = np.random.default_rng(0)
    figures: dict = {"views": args.views}
    for size in args.sizes:
        started = time.perf_counter()
        renderer = ShapeRenderer(size, library)
        create_s = time.perf_counter() - started
        per_size: dict = {"create_renderer_ms": round(create_s * 1000, 1)}
        for category in CATEGORIES:
            shape = generate_shape(category, seed=7)
            vocab = vocabulary(category)
            mats = assign_materials(category, [p.label for p in shape.parts], library, rng)
            t0 = time.perf_counter()
            renderer.set_shape([RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape.parts, mats)])
            cameras = [sample_camera(rng, shape.bounds()) for _ in range(args.views)]
            rig = sample_rig(rng, "studio")
            renderer.render_view(cameras[0], rig)  # first render compiles shaders and uploads textures
            setup_s = time.perf_counter() - t0
            color_t, label_t = [], []
            for cam in cameras:
                t = time.perf_counter()
                renderer.render_color(cam, rig)
                color_t.append(time.perf_counter() - t)
                t = time.perf_counter()
                renderer.render_labels(cam)
                label_t.append(time.perf_counter() - t)
            total = sum(color_t) + sum(label_t)
            per_size[category] = {
                "faces": shape.face_count(),
                "parts": len(shape.parts),
                "setup_ms": round(setup_s * 1000, 1),
                "color": _percentiles(color_t),
                "labels": _percentiles(label_t),
                "views_per_second": round(len(cameras) / total, 2),
            }
            print(
                f"{size}px {category:6s} {shape.face_count():6d} faces: colour p50 {per_size[category]['color']['p50_ms']} ms,"
                f" labels p50 {per_size[category]['labels']['p50_ms']} ms, {per_size[category]['views_per_second']} views/s"
                f" (colour + labels), scene setup {setup_s * 1000:.0f} ms"
            )
        renderer.close()
        figures[str(size)] = per_size
    _write(args.json, figures)
    return 0


def dense_shape(target_faces: int = 20_000):
    """A generated chair whose parts are subdivided until the shape has about ``target_faces`` faces."""
    import trimesh

    from tmt.shapes import Part, Shape, generate_shape
    from tmt.shapes.uv import box_project_uv

    shape = generate_shape("chair", seed=11, family="armchair")
    while shape.face_count() * 4 <= target_faces * 1.1:
        parts = []
        for p in shape.parts:
            v, f = trimesh.remesh.subdivide(p.mesh.vertices, p.mesh.faces)
            parts.append(Part(p.name, p.label, box_project_uv(trimesh.Trimesh(v, f, process=False))))
        shape = Shape(shape.category, shape.family, shape.name, parts)
    return shape


def _bench_transfer(args: argparse.Namespace) -> int:
    import resource
    import tempfile

    from services.pipeline import STAGES, TransferOptions, TransferPipeline
    from tmt.shapes import write_glb

    samples = Path(__file__).resolve().parents[2] / "samples"
    photo = (samples / "exemplar.jpg").read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        dense = Path(tmp) / "dense.glb"
        write_glb(dense_shape(), dense)
        cases = {"sample": (samples / "chair.glb").read_bytes(), "dense_20k": dense.read_bytes()}
    started = time.perf_counter()
    pipeline = TransferPipeline(models_dir=args.models)
    first = pipeline.run(photo, cases["sample"], TransferOptions())
    figures: dict = {"cold_start_ms": round((time.perf_counter() - started) * 1000, 1), "runs": args.runs}
    print(f"cold start (load models, first job): {figures['cold_start_ms']:.0f} ms")
    for name, shape_bytes in cases.items():
        totals, stages = [], {stage: [] for stage, _ in STAGES}
        for _ in range(args.runs):
            t = time.perf_counter()
            result = pipeline.run(photo, shape_bytes, TransferOptions())
            totals.append(time.perf_counter() - t)
            for stage, ms in result.report["timings_ms"].items():
                stages[stage].append(ms)
        figures[name] = {
            "end_to_end": _percentiles(totals),
            "stages_p50_ms": {k: round(float(np.median(v)), 1) for k, v in stages.items()},
            "parts": len(result.report["parts"]),
        }
        print(
            f"{name}: p50 {figures[name]['end_to_end']['p50_ms']} ms, p95 {figures[name]['end_to_end']['p95_ms']} ms;"
            f" stages p50 {figures[name]['stages_p50_ms']}"
        )
    pipeline.close()
    figures["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    print(f"peak memory (max RSS): {figures['peak_rss_mb']} MB")
    del first
    _write(args.json, figures)
    return 0


def _bench_uv(args: argparse.Namespace) -> int:
    import trimesh

    from tmt.bench.uv import compare

    shape = dense_shape(args.faces)
    merged = trimesh.util.concatenate([p.mesh for p in shape.parts])
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    figures = compare(merged)
    for method in ("box_projection", "xatlas"):
        f = figures[method]
        print(
            f"{method:15s} {f['seconds'] * 1000:8.1f} ms on {figures['faces']} faces; stretch p05/median/p95"
            f" {f['stretch_p05']}/{f['stretch_median']}/{f['stretch_p95']}, area within 20% of metric"
            f" {f['area_within_20pct']:.0%}, vertices x{f['vertex_growth']}"
        )
    _write(args.json, figures)
    return 0


def _bench_models(args: argparse.Namespace) -> int:
    from training.bench import bench_models

    _write(args.json, bench_models(args.models, args.runs, batch=args.batch))
    return 0


def _bench_fuzz(args: argparse.Namespace) -> int:
    from tmt.bench.fuzz import print_figures, run_fuzz

    figures = run_fuzz(args.examples, args.seconds, args.cap)
    print_figures(figures)
    _write(args.json, figures)
    found = sum(figures[t][k] for t in ("photo", "glb") for k in ("crashes", "hangs"))
    return 1 if found else 0


def _bench_api_fuzz(args: argparse.Namespace) -> int:
    from tmt.bench.api_fuzz import find_schemathesis, run_api_fuzz

    figures = run_api_fuzz(args.max_examples, args.max_time, find_schemathesis(args.schemathesis), Path(args.reports))
    print(
        f"schemathesis: {figures.get('operations', '?')} operations, {figures.get('operations_failed', '?')} failed,"
        f" {figures['server_errors_logged_by_api']} server errors in the API log, {figures['seconds']} s"
    )
    for line in figures["summary"]:
        print(f"  {line}")
    _write(args.json, figures)
    return 1 if figures["server_errors_logged_by_api"] or figures.get("operations_failed") else 0


def _bench_load(args: argparse.Namespace) -> int:
    from tmt.bench.load import bench_load

    figures = bench_load(
        args.layouts,
        args.jobs,
        args.clients,
        args.poll,
        args.previews,
        args.api_processes,
        args.nice,
        args.client_processes,
        args.wait,
        args.ramp,
        args.rounds,
    )
    _write(args.json, figures)
    return 0 if all(f["errors"] == 0 for r in figures["rounds"] for f in r.values()) else 1


def _bench_api_cost(args: argparse.Namespace) -> int:
    from tmt.bench.api_cost import bench_api_cost

    _write(args.json, bench_api_cost(args.submits, args.polls))
    return 0


def _bench_scaling(args: argparse.Namespace) -> int:
    from tmt.bench.scaling import bench_scaling

    _write(args.json, bench_scaling(args.jobs, args.python_units, args.rounds))
    return 0


def _bench_faults(args: argparse.Namespace) -> int:
    from tmt.bench.faults import bench_faults

    figures = bench_faults(args.trials)
    _write(args.json, figures)
    return 0 if figures["ok"] == figures["trials"] else 1


def _bench_batch(args: argparse.Namespace) -> int:
    from tmt.bench.batch import bench_batch

    figures = bench_batch(
        args.rows, args.interrupt_after, args.workers, args.signal, args.concurrency, args.keep
    )
    _write(args.json, figures)
    return 0 if figures["ok"] else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="benchmarks that print figures and write JSON")
    sub = bench.add_subparsers(dest="bench_command", metavar="SUBCOMMAND", required=True)
    shapes = sub.add_parser("shapes", help="shapes generated and written per second")
    shapes.add_argument("--count", type=int, default=20)
    shapes.add_argument("--tmp", default="/tmp")
    shapes.add_argument("--json", default="out/bench/shapes.json")
    shapes.set_defaults(func=_bench_shapes)
    render = sub.add_parser("render", help="renders per second (PBR colour + label map)")
    render.add_argument("--views", type=int, default=20)
    render.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    render.add_argument("--json", default="out/bench/render.json")
    render.set_defaults(func=_bench_render)
    uv = sub.add_parser("uv", help="UV mapping: box projection against xatlas (speed and stretch)")
    uv.add_argument("--faces", type=int, default=20_000)
    uv.add_argument("--json", default="out/bench/uv.json")
    uv.set_defaults(func=_bench_uv)
    models = sub.add_parser("models", help="per-model latency: onnxruntime vs torch eager, batch 1 and a typical batch")
    models.add_argument("--models", default="models")
    models.add_argument("--runs", default="runs", help="training runs with model.pt (torch side; from make models)")
    models.add_argument("--batch", type=int, default=8)
    models.add_argument("--json", default="out/bench/models.json")
    models.set_defaults(func=_bench_models)
    transfer = sub.add_parser("transfer", help="tmt transfer warm and cold: per-stage ms, p50/p95, peak memory")
    transfer.add_argument("--runs", type=int, default=10)
    transfer.add_argument("--models", default=None, help="model directory (default: models/)")
    transfer.add_argument("--json", default="out/bench/transfer.json")
    transfer.set_defaults(func=_bench_transfer)
    fuzz = sub.add_parser("fuzz", help="the photo and GLB readers under hypothesis: crashes, hangs, examples/s")
    fuzz.add_argument("--examples", type=int, default=5000, help="per reader")
    fuzz.add_argument("--seconds", type=float, default=120.0, help="at most, per reader")
    fuzz.add_argument("--cap", type=float, default=2.0, help="per-example time cap (s); over it is a hang")
    fuzz.add_argument("--json", default="out/bench/fuzz.json")
    fuzz.set_defaults(func=_bench_fuzz)
    api_fuzz = sub.add_parser("api-fuzz", help="schemathesis against the API's OpenAPI spec: server errors (must be 0)")
    api_fuzz.add_argument("--max-examples", type=int, default=100, help="per operation")
    api_fuzz.add_argument("--max-time", type=int, default=300, help="seconds, at most")
    api_fuzz.add_argument("--schemathesis", default=None, help="the schemathesis command (default: .venv-bench)")
    api_fuzz.add_argument("--reports", default="out/bench/api-fuzz")
    api_fuzz.add_argument("--json", default="out/bench/api_fuzz.json")
    api_fuzz.set_defaults(func=_bench_api_fuzz)
    load = sub.add_parser("load", help="concurrent clients against the service on loopback, 1 and 2 workers")
    load.add_argument("--jobs", type=int, default=500, help="jobs in all, per layout")
    load.add_argument("--clients", type=int, default=50, help="concurrent clients (submit, poll, repeat)")
    load.add_argument("--layouts", nargs="+", default=["1x1", "2x1", "1x2"], help="PROCESSESxCONCURRENCY")
    load.add_argument("--poll", type=float, default=1.0, help="client poll interval, seconds")
    load.add_argument("--wait", type=float, default=0.0, help="long-poll instead: GET /transfer/{id}?wait=SECONDS")
    load.add_argument("--ramp", type=float, default=1.0, help="start the clients spread over this many seconds")
    load.add_argument("--rounds", type=int, default=1, help="run the layouts this many times, alternating")
    load.add_argument("--previews", action="store_true", help="render previews too (default: pipeline only)")
    load.add_argument("--api-processes", type=int, default=1, help="uvicorn processes (tmt serve --workers)")
    load.add_argument("--nice", type=int, default=0, help="run the workers at this nice level")
    load.add_argument(
        "--client-processes", type=int, default=1, help="spread the client threads over this many processes"
    )
    load.add_argument("--json", default="out/bench/load.json")
    load.set_defaults(func=_bench_load)
    api_cost = sub.add_parser("api-cost", help="the API's CPU per submission and per poll (one client, no worker)")
    api_cost.add_argument("--submits", type=int, default=200)
    api_cost.add_argument("--polls", type=int, default=1000)
    api_cost.add_argument("--json", default="out/bench/api_cost.json")
    api_cost.set_defaults(func=_bench_api_cost)
    scaling = sub.add_parser("scaling", help="the pipeline in one process, then two at once: the 2x1 / 1x1 ceiling")
    scaling.add_argument("--jobs", type=int, default=25, help="pipeline runs per process")
    scaling.add_argument("--python-units", type=int, default=30, help="millions of loop steps per process")
    scaling.add_argument("--rounds", type=int, default=3)
    scaling.add_argument("--json", default="out/bench/scaling.json")
    scaling.set_defaults(func=_bench_scaling)
    faults = sub.add_parser("faults", help="SIGKILL a worker in each stage of a job: done once, files whole")
    faults.add_argument("--trials", type=int, default=20)
    faults.add_argument("--json", default="out/bench/faults.json")
    faults.set_defaults(func=_bench_faults)
    batch = sub.add_parser("batch", help="tmt batch over many pairs, interrupted part-way and resumed")
    batch.add_argument("--rows", type=int, default=1000)
    batch.add_argument("--interrupt-after", type=int, default=100, help="results before the interruption")
    batch.add_argument("--signal", choices=["INT", "KILL", "TERM"], default="KILL")
    batch.add_argument("--workers", type=int, default=2, help="worker processes (concurrency 1 each)")
    batch.add_argument("--concurrency", type=int, default=4, help="tmt batch --concurrency")
    batch.add_argument("--keep", action="store_true", help="keep the logs and results")
    batch.add_argument("--json", default="out/bench/batch.json")
    batch.set_defaults(func=_bench_batch)
