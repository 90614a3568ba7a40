"""Camera pose network: framing, flip augmentation, losses, decoding, the mirror metric, a smoke run, resume, ONNX."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import cv2
import numpy as np
import onnx
import pytest
import torch

from tmt.data.build import BuildConfig, build_dataset
from tmt.vision.crop import MARGIN, crop_resize, object_box
from training.common import load_checkpoint, onnx_session
from training.pose.cli import add_export_parser, add_train_parser
from training.pose.dataset import (
    CROP_FILL,
    PoseDataset,
    build_dirs,
    composite_white,
    prepare_input,
    read_color,
)
from training.pose.export import INPUT_NAME, export, golden_paths, sidecar_path
from training.pose.model import (
    OUTPUT_NAMES,
    PoseNet,
    PoseNetConfig,
    angle_error_deg,
    azimuth_bin,
    decode,
    pose_metrics,
    wrap_deg,
)
from training.pose.train import TrainConfig, pose_loss, soft_bin_targets, train


@pytest.fixture(autouse=True)
def one_thread():
    """The machines are shared: one torch thread, as the smoke preset's training uses."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, library):
    out = tmp_path_factory.mktemp("pose-data")
    build_dataset(
        BuildConfig("chair", shapes=3, views=2, seed=1, size=64, test_every=3), out, library=library
    )
    return out


@pytest.fixture(scope="module")
def run(data_dir, tmp_path_factory):
    """A smoke run stopped at step 4, then resumed to 8: (out_dir, summary, log records of both sessions)."""
    out = tmp_path_factory.mktemp("pose-run")
    records: list[dict] = []
    train("smoke", data_dir, out, steps=4, log=records.append)
    summary = train("smoke", data_dir, out, steps=8, log=records.append)
    return out, summary, records


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory):
    out_dir, _, _ = run
    onnx_path = tmp_path_factory.mktemp("pose-export") / "pose.onnx"
    return onnx_path, export(out_dir / "model.pt", onnx_path, parity_batch=4)


# --------------------------------------------------------------------------- angles, metrics, decoding


def test_angles_wrap():
    assert wrap_deg(190.0) == pytest.approx(-170.0)
    assert wrap_deg(-180.0) == pytest.approx(-180.0)
    assert angle_error_deg(170.0, -170.0) == pytest.approx(20.0)
    assert azimuth_bin(np.array([-180.0, -165.1, 0.0, 179.9, 180.0]), 24).tolist() == [0, 0, 12, 23, 0]


def test_mirror_metric_on_a_hand_made_example():
    true = np.array([60.0, 60.0, -90.0, 40.0, 10.0, 10.0, -30.0])
    pred = np.array([58.0, -55.0, 85.0, 5.0, -10.0, 50.0, -30.0])
    m = pose_metrics(pred, true, mirror_min_azimuth=15.0, mirror_margin=15.0)
    # Eligible (|az| > 15): 60, 60, -90, 40, -30. Mirror mistakes: -55 for 60 (5 vs 115),
    # 85 for -90 (5 vs 175). 5 for 40 is 35 from the truth and 45 from the mirror: not one.
    # The views at 10 degrees are left out, however wrong.
    assert m["mirror_views"] == 5
    assert m["mirror_share"] == pytest.approx(2 / 5)
    errors = [2.0, 115.0, 175.0, 35.0, 20.0, 40.0, 0.0]
    assert m["azimuth_median_deg"] == pytest.approx(np.median(errors))
    assert m["azimuth_acc_15"] == pytest.approx(2 / 7)
    assert m["azimuth_acc_30"] == pytest.approx(3 / 7)
    # Closer to the mirror by less than the margin is not counted: -5 is 45 from 40 and 35 from -40;
    # -10 is 50 and 30, closer by 20.
    assert pose_metrics([-5.0], [40.0], mirror_margin=15.0)["mirror_share"] == 0.0
    assert pose_metrics([-10.0], [40.0], mirror_margin=15.0)["mirror_share"] == 1.0


def _outputs(bin_index: int, sincos_deg: float, k: int = 24, elevation: float = 20.0, fov: float = 40.0):
    logits = np.full((1, k), -10.0, np.float32)
    logits[0, bin_index] = 10.0
    r = np.radians(sincos_deg)
    return (
        logits,
        np.array([[np.sin(r), np.cos(r)]], np.float32),
        np.array([elevation], np.float32),
        np.array([fov], np.float32),
    )


def test_decode_modes():
    config = PoseNetConfig.preset("smoke")
    centres = config.bin_centres_deg()
    b = int(azimuth_bin(50.0, 24))
    # The regression agrees with the bins: hybrid keeps the regression's finer answer.
    d = decode(_outputs(b, 50.0), config)
    assert d["azimuth_deg"][0] == pytest.approx(50.0, abs=1e-4)
    assert d["azimuth_bins_deg"][0] == pytest.approx(centres[b], abs=1e-3)
    assert d["elevation_deg"][0] == pytest.approx(20.0) and d["fov_deg"][0] == pytest.approx(40.0)
    assert d["confidence"][0] == pytest.approx(1.0)
    # The regression says the mirror: hybrid trusts the bins; sincos mode does not.
    d = decode(_outputs(b, -50.0), config)
    assert d["azimuth_deg"][0] == pytest.approx(centres[b], abs=1e-3)
    assert decode(_outputs(b, -50.0), config, mode="sincos")["azimuth_deg"][0] == pytest.approx(
        -50.0, abs=1e-4
    )
    # Mirror probability: all mass in the bin of -azimuth.
    d = decode(_outputs(int(azimuth_bin(-50.0, 24)), 50.0), config, mode="sincos")
    assert d["mirror_probability"][0] == pytest.approx(1.0)
    # Dict input by output name (as from onnxruntime) and torch tensors give the same.
    o = _outputs(3, -130.0)
    by_name = decode(dict(zip(OUTPUT_NAMES, o)))
    tensors = decode([torch.from_numpy(a) for a in o])
    assert by_name["azimuth_deg"] == pytest.approx(tensors["azimuth_deg"])


def test_soft_bin_targets_peak_at_the_right_bin_and_wrap():
    az = torch.tensor([-179.0, 0.1, 95.0, 179.0])
    t = soft_bin_targets(az, 24, 7.5)
    assert torch.allclose(t.sum(1), torch.ones(4))
    assert t.argmax(1).tolist() == azimuth_bin(az.numpy(), 24).tolist()
    assert t[0, 23] > 0.01 and t[3, 0] > 0.01  # neighbours across +-180
    hard = soft_bin_targets(az, 24, 0.0)
    assert hard.sum(1).tolist() == [1.0] * 4


# --------------------------------------------------------------------------- data


def test_cutout_composited_over_white():
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[0, 0] = (200, 10, 10, 255)
    rgba[0, 1] = (0, 0, 0, 0)
    rgba[1, 0] = (0, 0, 0, 128)
    rgb = composite_white(rgba)
    assert rgb[0, 0].tolist() == [200, 10, 10]
    assert rgb[0, 1].tolist() == [255, 255, 255]
    assert rgb[1, 0].tolist() == [127, 127, 127]


def test_dataset_framing_is_the_inference_framing(data_dir):
    ds = PoseDataset(data_dir, "train", input_size=48)
    split = json.loads((data_dir / "split.json").read_text())
    assert len(ds) == 2 * len(split["train"])
    shape_id, stem = ds.views[0].name.split("/")[1:]
    rgb = read_color(data_dir / shape_id / f"{stem}_color.png")
    mask = cv2.imread(str(data_dir / shape_id / f"{stem}_mask.png"), cv2.IMREAD_GRAYSCALE)
    expected = crop_resize(rgb, object_box(mask > 0, MARGIN), 48, fill=CROP_FILL)
    assert np.array_equal(ds.images[0], expected)
    x, targets = ds.batch([0, 1])
    assert x.shape == (2, 3, 48, 48) and x.dtype == torch.float32
    assert np.allclose(x[0].numpy(), prepare_input(rgb, mask, 48)[0])
    cam = json.loads((data_dir / shape_id / f"{stem}_camera.json").read_text())["camera"]
    assert targets["azimuth_deg"][0].item() == pytest.approx(cam["azimuth_deg"], abs=1e-4)
    assert targets["elevation_deg"][0].item() == pytest.approx(cam["elevation_deg"], abs=1e-4)


def test_flip_augmentation_negates_the_azimuth(data_dir):
    ds = PoseDataset(
        data_dir, "train", input_size=48, augment=True, flip=1.0, box_jitter=0.0, colour_jitter=0.0
    )
    plain, t_plain = PoseDataset(data_dir, "train", input_size=48).batch(range(len(ds)))
    x, t = ds.batch(np.arange(len(ds)), np.random.default_rng(0))
    assert torch.allclose(t["azimuth_deg"], -t_plain["azimuth_deg"])
    assert torch.equal(t["elevation_deg"], t_plain["elevation_deg"])
    # The context crop's centre, flipped, is the plain crop flipped (up to the second resampling).
    assert (x - plain.flip(3)).abs().mean() < 0.05
    ds.flip = 0.0
    x, t = ds.batch(np.arange(len(ds)), np.random.default_rng(0))
    assert torch.allclose(t["azimuth_deg"], t_plain["azimuth_deg"])


# --------------------------------------------------------------------------- model and training


def test_model_shapes_and_feature_head_split():
    torch.manual_seed(0)
    config = PoseNetConfig.preset("smoke")
    net = PoseNet(config).eval()
    x = torch.randn(3, 3, config.input_size, config.input_size)
    features = net.forward_features(x)
    assert features.shape == (3, net.num_features)
    logits, sincos, elevation, fov = net.forward_head(features)
    assert logits.shape == (3, config.azimuth_bins) and sincos.shape == (3, 2)
    assert elevation.shape == (3,) and fov.shape == (3,)
    assert torch.allclose(sincos.norm(dim=1), torch.ones(3), atol=1e-5)
    assert PoseNetConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_loss_goes_down_on_a_fixed_batch(data_dir):
    torch.manual_seed(0)
    config = TrainConfig.preset("smoke")
    ds = PoseDataset(data_dir, "train", input_size=config.model.input_size)
    x, targets = ds.batch(np.arange(len(ds)))
    net = PoseNet(config.model)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        loss, terms = pose_loss(net(x), targets, config.model, config.weights, config.bin_sigma_deg)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(terms["loss"])
    # The soft bin targets keep the cross entropy above their entropy (about 1), so not to zero.
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:3]), losses


def test_smoke_run_logs_checkpoints_and_resumes(run, data_dir):
    out, summary, records = run
    assert (out / "model.pt").exists() and (out / "checkpoints" / "last.pt").exists()
    assert json.loads((out / "metrics.json").read_text())["steps"] == 8
    resume = [r for r in records if r.get("event") == "resume"]
    assert len(resume) == 1 and resume[0]["step"] == 4
    steps = [r for r in records if "loss" in r and "event" not in r]
    assert [r["step"] for r in steps] == [2, 4, 6, 8]
    for r in steps:
        assert {"l_bins", "l_sincos", "l_elev", "l_fov", "steps_per_s", "lr"} <= set(r)
        assert np.isfinite(r["loss"]) and r["steps_per_s"] > 0
    log = (out / "train.log").read_text()
    assert "event=resume" in log and "steps_per_s=" in log
    m = summary["metrics"]
    assert m["views"] == 2
    assert {
        "azimuth_median_deg",
        "elevation_median_deg",
        "fov_median_deg",
        "mirror_share",
        "azimuth_acc_15",
        "azimuth_acc_30",
    } <= set(m)
    ckpt = load_checkpoint(out / "model.pt")
    assert PoseNetConfig.from_dict(ckpt["model_config"]) == TrainConfig.preset("smoke").model
    assert ckpt["step"] == 8 and ckpt["seed"] == 0
    other = dict(TrainConfig.preset("smoke").to_dict(), lr=1.0)
    with pytest.raises(ValueError, match="another config"):
        train(TrainConfig.from_dict(other), data_dir, out, steps=8)


def test_prefetching_threads_see_the_same_batches(data_dir, tmp_path):
    weights = []
    for prefetch in (0, 2):
        config = replace(TrainConfig.preset("smoke"), steps=3, prefetch=prefetch)
        train(config, [data_dir], tmp_path / f"prefetch{prefetch}")
        weights.append(load_checkpoint(tmp_path / f"prefetch{prefetch}" / "model.pt")["model"])
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_build_dirs_accepts_a_directory_of_builds(data_dir):
    assert data_dir in build_dirs([data_dir.parent])
    assert build_dirs(data_dir) == [data_dir]


# --------------------------------------------------------------------------- export


def test_export_checks_parity_and_sidecar(exported, run):
    onnx_path, sidecar = exported
    onnx.checker.check_model(str(onnx_path), full_check=True)
    graph = onnx.load(str(onnx_path)).graph
    assert [i.name for i in graph.input] == [INPUT_NAME]
    assert [o.name for o in graph.output] == list(OUTPUT_NAMES)
    assert graph.input[0].type.tensor_type.shape.dim[0].dim_param  # dynamic batch axis
    for name, entry in sidecar["parity"]["outputs"].items():
        assert entry["max_abs"] <= 1e-4, name
    on_disk = json.loads(sidecar_path(onnx_path).read_text())
    for key in (
        "input_size",
        "normalisation",
        "channel_order",
        "preprocessing",
        "azimuth",
        "output_names",
        "training",
        "metrics",
        "parity",
        "golden",
        "latency",
    ):
        assert key in on_disk, key
    assert on_disk["preprocessing"]["crop_margin"] == MARGIN
    assert on_disk["azimuth"]["bins"] == 24 and len(on_disk["azimuth"]["bin_centres_deg"]) == 24
    assert on_disk["training"]["seed"] == 0 and on_disk["training"]["data"]
    assert on_disk["metrics"]["test"]["views"] == 2
    assert on_disk["training"]["train_seconds"] > 0


def test_golden_files_and_decoding_from_onnxruntime(exported):
    onnx_path, sidecar = exported
    golden_in, golden_out = golden_paths(onnx_path)
    x = np.load(golden_in)
    expected = np.load(golden_out)
    session = onnx_session(onnx_path)
    got = session.run(list(OUTPUT_NAMES), {INPUT_NAME: x})
    for name, g in zip(OUTPUT_NAMES, got):
        assert np.allclose(g, expected[name], atol=1e-4), name
    assert np.argmax(got[0], axis=1).tolist() == sidecar["golden"]["expected_azimuth_bin"]
    d = decode(dict(zip(OUTPUT_NAMES, got)))
    assert d["azimuth_deg"] == pytest.approx(sidecar["golden"]["expected_azimuth_deg"], abs=1e-2)
    assert np.all((d["azimuth_deg"] >= -180.0) & (d["azimuth_deg"] < 180.0))
    assert np.all(np.isfinite(d["elevation_deg"])) and np.all(np.abs(d["elevation_deg"]) <= 90.0)
    assert np.all((d["fov_deg"] > 0.0) & (d["fov_deg"] < 180.0))
    three = np.concatenate([x, x[:1]])  # another batch size than the export's
    assert session.run(["azimuth_logits"], {INPUT_NAME: three})[0].shape == (3, 24)


def test_cli_parsers():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    train_sub = sub.add_parser("train").add_subparsers(dest="network")
    export_sub = sub.add_parser("export").add_subparsers(dest="network")
    add_train_parser(train_sub)
    add_export_parser(export_sub)
    args = parser.parse_args(
        ["train", "pose", "--data", "a", "b", "--out", "o", "--preset", "smoke", "--steps", "5"]
    )
    assert args.data == ["a", "b"] and args.preset == "smoke" and args.steps == 5 and callable(args.func)
    args = parser.parse_args(["export", "pose", "--checkpoint", "c.pt"])
    assert args.out == "models/pose.onnx" and callable(args.func)
