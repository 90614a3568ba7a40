"""The part labeller at run time: ``models/part_labeller.onnx`` with onnxruntime.

Trained by ``training.labeller`` on generated shapes. Given a shape's part meshes it gives the
shape's category probabilities and, for a category, each part's label path and how sure it is.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from tmt.labels import CATEGORIES
from tmt.shapes.labelling.features import shape_and_part_features

INPUT_NAME = "parts"
OUTPUT_NAMES = ("category", *(f"labels_{c}" for c in CATEGORIES))


def _softmax(logits: np.ndarray) -> np.ndarray:
    e = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


@dataclass
class GeometryLabels:
    category_probs: dict[str, float]
    labels: dict[str, list[str]]  # per category: each part's most likely label path
    confidence: dict[str, list[float]]  # its probability


class PartLabeller:
    """The labeller over any runner of its graph: ``run(rows) -> {output name: array}``.

    The service wraps its ``services.models.OnnxModel`` (checked and hashed like every model);
    ``from_path`` opens the file directly (training, tests).
    """

    def __init__(self, classes: dict[str, list[str]], run: Callable[[np.ndarray], dict[str, np.ndarray]]) -> None:
        self.classes = classes
        self._run = run

    @classmethod
    def from_path(cls, onnx_path: str | Path) -> PartLabeller:
        import onnxruntime as ort

        path = Path(onnx_path)
        sidecar = json.loads(path.with_suffix(".json").read_text())
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        return cls(sidecar["classes"], lambda rows: dict(zip(OUTPUT_NAMES, session.run(list(OUTPUT_NAMES), {INPUT_NAME: rows}))))

    def label(self, meshes: list[trimesh.Trimesh]) -> GeometryLabels:
        shape_f, part_f = shape_and_part_features(meshes)
        rows = np.concatenate([part_f, np.repeat(shape_f[None], len(part_f), 0)], axis=1).astype(np.float32)
        outputs = self._run(rows)
        cat = _softmax(outputs["category"][0])
        labels, confidence = {}, {}
        for c in CATEGORIES:
            probs = _softmax(outputs[f"labels_{c}"])
            best = probs.argmax(axis=1)
            labels[c] = [self.classes[c][k] for k in best]
            confidence[c] = [float(probs[i, k]) for i, k in enumerate(best)]
        return GeometryLabels({c: float(p) for c, p in zip(CATEGORIES, cat)}, labels, confidence)
