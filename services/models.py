"""The ONNX models under ``models/``: sessions, sidecars and checksums, loaded once per process.

A sidecar (``<name>.json`` beside ``<name>.onnx``) says what inference needs: input size,
normalisation, vocabularies. A missing or corrupt file is a start-up error that names the
file, so a worker refuses to start rather than failing every job.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"


class ModelError(RuntimeError):
    """A model file is missing, corrupt or does not match its sidecar."""


@dataclass
class OnnxModel:
    name: str
    path: Path
    sidecar: dict
    sha256: str
    session: object  # onnxruntime.InferenceSession

    @property
    def input_names(self) -> list[str]:
        return [i.name for i in self.session.get_inputs()]

    @property
    def output_names(self) -> list[str]:
        return [o.name for o in self.session.get_outputs()]

    def run(self, **inputs: np.ndarray) -> dict[str, np.ndarray]:
        """Run with named float32 inputs; returns the outputs by name."""
        feeds = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in inputs.items()}
        return dict(zip(self.output_names, self.session.run(None, feeds)))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def load_model(name: str, models_dir: str | Path | None = None, threads: int | None = None) -> OnnxModel:
    """Load ``<models_dir>/<name>.onnx`` and its sidecar; ModelError names what is wrong."""
    import onnxruntime as ort

    directory = Path(models_dir or os.environ.get("TMT_MODELS_DIR") or MODELS_DIR)
    path, sidecar_path = directory / f"{name}.onnx", directory / f"{name}.json"
    for required in (path, sidecar_path):
        if not required.is_file():
            raise ModelError(f"model file {required} is missing (retrain with `tmt train`, or restore models/)")
    try:
        sidecar = json.loads(sidecar_path.read_text())
    except (OSError, ValueError) as err:
        raise ModelError(f"model sidecar {sidecar_path} is unreadable: {err}") from None
    options = ort.SessionOptions()
    # One job per worker process: a few intra-op threads, no inter-op pool.
    options.intra_op_num_threads = threads or int(os.environ.get("TMT_ORT_THREADS", "2"))
    options.inter_op_num_threads = 1
    # No spin-waiting after a run: on two cores the spinning pool of one model steals a core from the
    # stages that follow it (the object mask's backbone run made pose and projection 20-30 ms slower).
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        session = ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    except Exception as err:  # noqa: BLE001 - onnxruntime raises its own, unexported types for bad graphs
        raise ModelError(f"model file {path} could not be loaded by onnxruntime: {err}") from None
    return OnnxModel(name, path, sidecar, _sha256(path), session)
