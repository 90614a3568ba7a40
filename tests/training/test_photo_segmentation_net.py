"""The pipeline's part segmenter: maps from the committed backbone, a smoke run that resumes, ONNX export."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import torch

from services.models import MODELS_DIR, load_model
from services.photo_segmentation import segment_maps
from tmt.data.build import BuildConfig, build_dataset
from tmt.labels import vocabulary
from training.common import onnx_session
from training.photo_segmentation.export import export
from training.photo_segmentation.maps import MAP_NAMES
from training.photo_segmentation.train import MapSet, TrainConfig, train


def test_smoke_run_builds_maps_resumes_and_exports_with_parity(tmp_path, library):
    torch.set_num_threads(1)
    data = tmp_path / "data"
    build_dataset(BuildConfig("chair", shapes=3, views=2, seed=2, size=64, test_every=3), data, library=library)
    config = replace(TrainConfig(), steps=4, batch_size=2, checkpoint_every=2, log_every=1, workers=1, threads=1)
    config = replace(config, maps=replace(config.maps, copies=1))
    out = tmp_path / "run"
    backbone = MODELS_DIR / "material_backbone.onnx"
    assert train(config, data, out, backbone, stop_at=2) is None  # interrupted after step 2
    summary = train(config, data, out, backbone)  # resumes from the step-2 checkpoint, the maps kept
    assert summary["steps"] == 4
    log = (out / "train.log").read_text()
    assert "step=2 " in log and "step=4 " in log and log.count("step=1 ") == 1
    maps = MapSet(out / "maps-train.npz")
    assert len(maps) == 4 and [m.shape[1] for m in maps.maps] == [24, 40, 112, 320] and maps.labels.shape[1:] == (112, 112)
    assert 0 <= summary["test_metrics"]["pixel_accuracy"] <= 1
    sidecar = export(out / "model.pt", tmp_path / "photo_segmentation_chair.onnx")
    assert sidecar["parity"]["outputs"]["label_logits"]["max_abs"] < 1e-3
    assert sidecar["labels"]["count"] == len(vocabulary("chair"))
    held_out = MapSet(out / "maps-test.npz")
    inputs = {n: np.concatenate([m[:1]] * 3).astype(np.float32) for n, m in zip(MAP_NAMES, held_out.maps)}
    logits = onnx_session(tmp_path / "photo_segmentation_chair.onnx").run(None, inputs)[0]
    assert logits.shape == (3, len(vocabulary("chair")), 128, 128)
    assert "tmt train photo-segmentation" in json.loads((tmp_path / "photo_segmentation_chair.json").read_text())["training"]["command"]
    # The service's reader gives label ids on the object only.
    mask = np.zeros((128, 128), bool)
    mask[30:100, 40:90] = True
    labels = segment_maps(load_model("photo_segmentation_chair", tmp_path), {n: v[:1] for n, v in inputs.items()}, mask)
    assert labels.dtype == np.uint8 and not labels[~mask].any() and labels[mask].min() >= 1
