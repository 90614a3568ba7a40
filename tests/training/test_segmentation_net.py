"""The PhotoShape+ baseline's segmentation network: framing, a smoke run that resumes, ONNX export."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tmt.data.build import BuildConfig, build_dataset
from training.common import onnx_session
from training.segmentation.dataset import SegmentationSet, frame, segmentation_metrics
from training.segmentation.export import export
from training.segmentation.train import TrainConfig, train


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, library):
    out = tmp_path_factory.mktemp("seg-data")
    build_dataset(
        BuildConfig("chair", shapes=3, views=2, seed=2, size=64, test_every=3), out, library=library
    )
    return out


def test_framing_cuts_the_object_out_over_white():
    rgb = np.zeros((40, 40, 3), np.uint8)
    mask = np.zeros((40, 40), bool)
    mask[10:30, 15:25] = True
    framed = frame(rgb, mask, 32)
    assert framed.shape == (32, 32, 3)
    assert (framed[0, 0] == 255).all() and (framed[16, 16] == 0).all()  # background white, object kept


def test_metrics_of_a_perfect_and_a_wrong_map():
    truth = np.array([[0, 1, 1], [0, 2, 2]])
    assert segmentation_metrics(truth, truth, 3) == {"pixel_accuracy": 1.0, "mean_iou": 1.0}
    swapped = np.array([[0, 2, 2], [0, 1, 1]])
    assert segmentation_metrics(swapped, truth, 3) == {"pixel_accuracy": 0.0, "mean_iou": 0.0}


def test_smoke_run_resumes_and_exports_with_parity(data_dir, tmp_path):
    torch.set_num_threads(1)
    config = TrainConfig.preset("smoke")
    out = tmp_path / "run"
    assert train(config, data_dir, out, stop_at=2) is None  # interrupted after step 2
    summary = train(config, data_dir, out)  # resumes from the step-2 checkpoint
    assert summary["steps"] == 4
    log = (out / "train.log").read_text()
    assert "step=2 " in log and "step=4 " in log and log.count("step=1 ") == 1
    assert set(summary["test_metrics"]) >= {"pixel_accuracy", "mean_iou"}
    sidecar = export(out / "model.pt", tmp_path / "seg.onnx")
    assert sidecar["parity"]["outputs"]["label_logits"]["max_abs"] < 1e-3
    x, _ = SegmentationSet(data_dir, "test", sidecar["input_size"]).batch(np.arange(1))
    logits = onnx_session(tmp_path / "seg.onnx").run(None, {"image": np.concatenate([x, x, x])})[0]
    assert logits.shape == (3, sidecar["labels"]["count"], sidecar["input_size"], sidecar["input_size"])
    assert json.loads((tmp_path / "seg.json").read_text())["normalisation"]["mean"]


def test_the_train_and_export_commands_run_a_smoke_run_and_print_their_summaries(data_dir, tmp_path, capsys):
    """The shared command builder's options reach the config: --steps overrides the preset, --out is the run."""
    from tmt.cli import main

    out = tmp_path / "run"
    assert main(["train", "segmentation", "--data", str(data_dir), "--out", str(out), "--preset", "smoke",
                 "--steps", "3", "--threads", "1"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 3 and (out / "model.pt").exists()
    assert main(["export", "segmentation", "--checkpoint", str(out / "model.pt"), "--out", str(tmp_path / "s.onnx")]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) == {"onnx", "parity", "metrics"} and (tmp_path / "s.onnx").exists()
    with pytest.raises(SystemExit) as exit_info:  # a bad option value is a usage error, exit status 2
        main(["train", "segmentation", "--data", str(data_dir), "--out", str(out), "--steps", "0"])
    assert exit_info.value.code == 2
