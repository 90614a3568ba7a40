"""Helpers shared by the three networks' training code: seeding, checkpoints, run logs, ONNX export and checks."""

from __future__ import annotations

import json
import logging
import os
import random
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

logger = logging.getLogger(__name__)

OPSET = 17


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def set_threads(threads: int | None) -> None:
    """Pin torch's intra-op threads (the CPU machines are shared); ``None`` leaves torch's default."""
    if threads:
        torch.set_num_threads(int(threads))


# --------------------------------------------------------------------------- checkpoints


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write atomically (temp file + rename), so an interrupted run never leaves half a checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict:
    """Checkpoints hold only tensors and plain containers, so the safe loader reads them."""
    return torch.load(Path(path), map_location="cpu", weights_only=True)


def resume_training(path: Path, model, optimiser, schedule) -> int:
    """Load a run's ``last.pt`` into the model, optimiser and schedule when it exists; returns the step reached."""
    if not path.exists():
        return 0
    ckpt = load_checkpoint(path)
    model.load_state_dict(ckpt["model"])
    optimiser.load_state_dict(ckpt["optimiser"])
    schedule.load_state_dict(ckpt["schedule"])
    return int(ckpt["step"])


def save_training(path: Path, model, optimiser, schedule, step: int) -> Path:
    """``resume_training``'s counterpart."""
    state = {"model": model.state_dict(), "optimiser": optimiser.state_dict(), "schedule": schedule.state_dict()}
    return save_checkpoint(path, {**state, "step": step})


def write_json(path: str | Path, data: object) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


class RunLog:
    """Appends ``key=value`` lines to a run's log file (and to the module logger)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, record: dict) -> str:
        parts = []
        for key, value in record.items():
            if isinstance(value, float):
                value = f"{value:.5g}"
            parts.append(f"{key}={value}")
        line = " ".join(parts)
        with self.path.open("a") as f:
            f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {line}\n")
        logger.info(line)
        return line


# --------------------------------------------------------------------------- ONNX


def export_onnx(
    module: torch.nn.Module,
    example: torch.Tensor,
    path: str | Path,
    *,
    input_name: str,
    output_names: Sequence[str],
    opset: int = OPSET,
) -> Path:
    """Export with the legacy (TorchScript) exporter and a dynamic batch axis on every input and output."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module.eval()
    dynamic = {input_name: {0: "batch"}, **{name: {0: "batch"} for name in output_names}}
    with torch.no_grad(), warnings.catch_warnings():
        # The legacy exporter is chosen on purpose (STACK-NOTES: dynamo needs onnxscript); silence its notice.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module,
            (example,),
            str(path),
            input_names=[input_name],
            output_names=list(output_names),
            dynamic_axes=dynamic,
            opset_version=opset,
            do_constant_folding=True,
            dynamo=False,  # the dynamo exporter needs onnxscript and ignores opset 17
        )
    return path


def check_onnx(path: str | Path) -> None:
    """``onnx.checker`` with shape inference and full checks; raises on an invalid model."""
    import onnx

    onnx.checker.check_model(str(path), full_check=True)


def onnx_session(path: str | Path, threads: int | None = 1):
    import onnxruntime as ort

    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def parity(
    module: torch.nn.Module,
    path: str | Path,
    inputs: np.ndarray,
    *,
    input_name: str,
    output_names: Sequence[str],
    atol: float = 1e-4,
    rtol: float = 1e-4,
) -> dict:
    """Run torch and onnxruntime on the same inputs; raises AssertionError beyond ``atol + rtol * |torch|``.

    Returns per-output max abs / max rel differences and the tolerance used.
    """
    module.eval()
    with torch.no_grad():
        expected = module(torch.from_numpy(inputs))
    if isinstance(expected, torch.Tensor):
        expected = (expected,)
    got = onnx_session(path).run(list(output_names), {input_name: inputs})
    report: dict = {"atol": atol, "rtol": rtol, "batch": int(inputs.shape[0]), "outputs": {}}
    failures = []
    for name, e, g in zip(output_names, expected, got):
        e = e.numpy()
        diff = np.abs(e - g)
        entry = {
            "max_abs": float(diff.max()) if diff.size else 0.0,
            "max_rel": float((diff / np.maximum(np.abs(e), 1e-6)).max()) if diff.size else 0.0,
        }
        report["outputs"][name] = entry
        if e.shape != g.shape or not np.all(diff <= atol + rtol * np.abs(e)):
            failures.append(f"{name}: shape {g.shape} vs {e.shape}, max abs diff {entry['max_abs']:.3g}")
    if failures:
        raise AssertionError("onnxruntime and torch disagree: " + "; ".join(failures))
    return report


def median_seconds(fn, repeats: int = 10) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def latency(
    module: torch.nn.Module, path: str | Path, inputs: np.ndarray, *, input_name: str, repeats: int = 10
):
    """Median seconds per call, torch eager vs onnxruntime (1 thread each), on ``inputs``."""
    module.eval()
    session = onnx_session(path, threads=1)
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        x = torch.from_numpy(inputs)
        times_t, times_o = [], []
        with torch.no_grad():
            module(x)
            session.run(None, {input_name: inputs})
            for _ in range(repeats):
                t = time.perf_counter()
                module(x)
                times_t.append(time.perf_counter() - t)
                t = time.perf_counter()
                session.run(None, {input_name: inputs})
                times_o.append(time.perf_counter() - t)
    finally:
        torch.set_num_threads(previous)
    return {
        "batch": int(inputs.shape[0]),
        "torch_s": float(np.median(times_t)),
        "onnxruntime_s": float(np.median(times_o)),
    }


def sidecar_path(onnx_path: str | Path) -> Path:
    """``models/x.onnx`` -> ``models/x.json``: what inference needs beside the model."""
    return Path(onnx_path).with_suffix(".json")


def golden_paths(onnx_path: str | Path, input_suffix: str = ".npy") -> tuple[Path, Path]:
    """The golden input (``.npy`` for one input, ``.npz`` for several) and output (``.npz``) files."""
    p = Path(onnx_path)
    return p.with_name(p.stem + ".golden_input" + input_suffix), p.with_name(p.stem + ".golden_output.npz")


def start_run(out_dir: Path, threads: int | None, seed: int, log=None):
    """Make the run directory, fix threads and seeds, open ``train.log``; returns ``emit(record)``,
    which writes a record to the log file and passes it to ``log`` (a printer) when given."""
    out_dir.mkdir(parents=True, exist_ok=True)
    set_threads(threads)
    seed_everything(seed)
    run_log = RunLog(out_dir / "train.log")

    def emit(record: dict) -> None:
        run_log.write(record)
        if log:
            log(record)

    return emit


def from_preset(cls, presets: dict[str, dict], name: str, overrides: dict):
    """``cls`` built from the named preset's fields with ``overrides`` on top (configs' ``preset``)."""
    if name not in presets:
        raise ValueError(f"unknown preset {name!r}; choose from {sorted(presets)}")
    return cls(**{**presets[name], **overrides})
