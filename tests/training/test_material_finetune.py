"""Material fine-tuning on translated pairs (paper 4.3): sample ground truth, pipeline-identical inputs,
a few steps with and without L_c, resume with the translation cache, and export of both predictors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from tmt.data.build import BuildConfig, build_dataset
from tmt.data.pairs import PairsConfig, build_pairs
from training.material.finetune import (
    FinetuneConfig,
    finetune,
    frame_regions,
    label_materials,
    material_sidecar,
    pair_samples,
    region_inputs,
)
from training.material.train import load_model


@pytest.fixture(scope="module")
def setup(tmp_path_factory, library):
    torch.set_num_threads(1)
    from training.material.train import train as train_material
    from training.translation.export import export as export_translation
    from training.translation.train import train as train_translation

    root = tmp_path_factory.mktemp("ft")
    pairs = root / "pairs"
    build_pairs(PairsConfig("chair", pairs=4, seed=1, size=64, test_every=2), pairs, library=library)
    data = root / "data"
    build_dataset(BuildConfig("chair", shapes=4, views=2, seed=1, size=64, test_every=4), data, library=library)
    train_material("smoke", data, root / "init", setting=2, steps=2, library=library)
    train_translation("smoke", pairs, root / "trans", steps=2)
    models = root / "models"
    models.mkdir()
    export_translation(root / "trans" / "model.pt", models / "translation_chair.onnx", data_dir=pairs, latency=False)
    return {"root": root, "pairs": pairs, "init": root / "init" / "model.pt", "models": models}


@pytest.fixture(scope="module")
def runs(setup, library):
    out = {}
    for use_c in (True, False):
        records: list[dict] = []
        d = setup["root"] / f"run_c{int(use_c)}"
        summary = finetune(
            [setup["pairs"]],
            d,
            init=setup["init"],
            models_dir=setup["models"],
            steps=3,
            batch_size=2,
            use_consistency=use_c,
            config=FinetuneConfig(checkpoint_every=2, log_every=1, warmup_steps=1, max_regions=8),
            library=library,
            log=records.append,
        )
        out[use_c] = (d, summary, records)
    return out


def _pair(setup, split="train"):
    ids = json.loads((setup["pairs"] / "split.json").read_text())[split]
    return setup["pairs"] / ids[0]


def _read(path):
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_sample_ground_truth_by_hand(setup):
    import cv2

    _, ckpt = load_model(setup["init"])
    sidecar = material_sidecar(ckpt)
    head = {int(m): i for i, m in enumerate(ckpt["materials"]["ids"])}
    pd = _pair(setup)
    info = json.loads((pd / "pair.json").read_text())
    p_s, o_s = _read(pd / "P_s.png"), _read(pd / "O_s.png")
    p_mask = _read(pd / "P_mask.png") > 0
    o_c = cv2.cvtColor(cv2.imread(str(pd / "O_c.png")), cv2.COLOR_BGR2RGB)
    ex_map = label_materials(info["exemplar"]["parts"])
    tg_map = label_materials(info["target"]["parts"])

    # A perfect translation (P̂_s = P_s): every region lies inside one true label -> its material, share 1.
    s = pair_samples(pd, o_c, p_s, sidecar, head)
    assert len(s.ex_material) > 0
    for lab, mat, share in zip(s.ex_label, s.ex_material, s.ex_share):
        assert mat == head[ex_map[int(lab)]] and share == 1.0
    # Projection samples: one per visible label, B's material for it, its recorded source.
    visible = [int(v) for v in np.unique(o_s[o_s > 0]) if (o_s == v).sum() >= 12]
    assert s.pr_label.tolist() == visible
    sources = {int(p["label_id"]): p["source"] for p in info["target"]["parts"].values()}
    for lab, mat, src in zip(s.pr_label, s.pr_material, s.pr_source):
        assert mat == head[tg_map[int(lab)]] and src == sources[int(lab)]
        if int(lab) in info["matched_label_ids"]:
            assert src == "label" and tg_map[int(lab)] == ex_map[int(lab)]

    # An under-segmented translation (the whole object one label): regions straddle parts, and the
    # ground truth is the material covering most of the region's pixels.
    one = np.where(p_mask, visible[0], 0).astype(np.uint8)
    s2 = pair_samples(pd, o_c, one, sidecar, head)
    from services.oversegment import material_regions, superpixels

    rgb = cv2.cvtColor(cv2.imread(str(pd / "P_c.png")), cv2.COLOR_BGR2RGB)
    regions = material_regions(superpixels(rgb, p_mask), one)
    true = np.full(p_s.shape, -1)
    for lab, m in ex_map.items():
        true[p_s == lab] = m
    expect = []
    for r in regions:
        u = true[r.mask]
        u = u[u >= 0]
        if len(u):
            vals, counts = np.unique(u, return_counts=True)
            expect.append(head[int(vals[np.argmax(counts)])])
    assert s2.ex_material.tolist() == expect
    assert (s2.ex_label == visible[0]).all()


def test_inputs_match_the_pipeline(setup, tmp_path):
    """Torch on finetune's inputs == services.predict.predict_regions on the exported ONNX of the same net."""
    from services.models import load_model as load_onnx
    from services.predict import predict_regions
    from training.material.export import export

    export(setup["init"], tmp_path / "material.onnx")
    onnx_model = load_onnx("material", tmp_path, threads=1)
    net, ckpt = load_model(setup["init"])
    sidecar = material_sidecar(ckpt)
    exported = onnx_model.sidecar
    assert sidecar["input_size"] == exported["input_size"] and sidecar["categories"] == exported["categories"]
    for key in ("mean", "std"):
        assert sidecar["normalisation"][key] == exported["normalisation"][key]
    for key in ("padding", "crop_margin", "crop_fill"):
        assert sidecar["preprocessing"][key] == exported["preprocessing"][key]
    import cv2

    pd = _pair(setup)
    rgb = cv2.cvtColor(cv2.imread(str(pd / "P_c.png")), cv2.COLOR_BGR2RGB)
    p_mask, p_s = _read(pd / "P_mask.png") > 0, _read(pd / "P_s.png")
    masks = [p_s == v for v in np.unique(p_s[p_s > 0])]
    expected = predict_regions(onnx_model, rgb, p_mask, masks)
    crop, fmasks = frame_regions(sidecar, rgb, p_mask, masks)
    with torch.no_grad():
        cat, mat, _ = net(torch.from_numpy(region_inputs(sidecar, crop, fmasks)))
    mc = np.array([sidecar["categories"].index(c) for c in ckpt["materials"]["categories"]])
    joint = mat.double().softmax(-1).numpy() * cat.double().softmax(-1).numpy()[:, mc]
    joint /= joint.sum(1, keepdims=True)
    np.testing.assert_allclose(joint, expected, atol=1e-4)


def test_finetune_runs_with_and_without_consistency(runs):
    for use_c, (d, summary, records) in runs.items():
        steps = [r for r in records if "step" in r and "loss" in r]
        assert [r["step"] for r in steps] == [1, 2, 3]
        for r in steps:
            assert math.isfinite(r["loss"])
            assert ("l_c" in r) == use_c
            for k in ("ex_l_cat", "ex_l_mat", "ex_l_dis", "pr_l_cat", "pr_l_mat", "pr_l_dis"):
                assert math.isfinite(r[k])
        assert summary["steps"] == 3 and summary["use_consistency"] == use_c
        for name in ("exemplar", "projection"):
            m = summary["test_metrics"][name]
            assert m["finetuned"]["samples"] == m["init"]["samples"] > 0
            for k in ("mat_acc", "cat_acc", "mat_dis"):
                assert math.isfinite(m["finetuned"][k]) and math.isfinite(m["init"][k])
            assert (d / name / "model.pt").exists()
        assert (d / "train.log").exists() and (d / "metrics.json").exists()
        assert len(list((d / "cache" / "chair").glob("*.npz"))) == 4


def test_consistency_changes_the_weights(runs):
    a, _ = load_model(runs[True][0] / "projection" / "model.pt")
    b, _ = load_model(runs[False][0] / "projection" / "model.pt")
    diffs = [float((p - q).abs().max()) for p, q in zip(a.state_dict().values(), b.state_dict().values()) if p.dtype.is_floating_point]
    assert max(diffs) > 0


def test_resume_uses_checkpoint_and_cache(runs, setup, library):
    d, summary, _ = runs[True]
    stamps = {p.name: p.stat().st_mtime_ns for p in (d / "cache" / "chair").glob("*.npz")}
    records: list[dict] = []
    again = finetune(
        [setup["pairs"]],
        d,
        init=setup["init"],
        models_dir=setup["models"],
        steps=3,
        batch_size=2,
        use_consistency=True,
        config=FinetuneConfig(checkpoint_every=2, log_every=1, warmup_steps=1, max_regions=8),
        library=library,
        log=records.append,
    )
    assert any(r.get("event") == "resume" and r["step"] == 3 for r in records)
    assert {p.name: p.stat().st_mtime_ns for p in (d / "cache" / "chair").glob("*.npz")} == stamps
    assert again["test_metrics"] == summary["test_metrics"]


def test_finetuned_checkpoints_export(runs, tmp_path):
    from training.material.export import export

    d, _, _ = runs[True]
    for name in ("exemplar", "projection"):
        sidecar = export(d / name / "model.pt", tmp_path / f"material_{name}.onnx")
        assert sidecar["parity"] and (tmp_path / f"material_{name}.json").exists()
        assert sidecar["metrics"]["test"]["samples"] > 0


def test_cli_registers_material_finetune():
    from tmt.cli import build_parser

    args = build_parser().parse_args(
        ["train", "material-finetune", "--data", "a", "b", "--out", "o", "--steps", "5", "--batch-size", "2", "--no-consistency"]
    )
    assert args.data == ["a", "b"] and args.steps == 5 and args.batch_size == 2 and args.no_consistency
    assert args.init == "runs/material/model.pt" and args.threads == 1
