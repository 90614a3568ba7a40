"""``tmt eval``: the benchmark's groups and determinism, the metrics, the alignment baseline, and a
small end-to-end run that writes the results page."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from services.photo_alignment import align_parts
from tests.eval.test_real import fake_real
from tests.integration.stack import REPO
from tmt.cli import main
from tmt.eval.benchmark import GROUPS, BenchmarkConfig, build_benchmark
from tmt.eval.metrics import frechet_distance, lab_distance, part_scores, summarise


def test_benchmark_groups_are_held_out_deterministic_and_differ_in_parts(tmp_path):
    config = BenchmarkConfig(pairs_per_group=2, categories=("chair",))
    first = build_benchmark(config, tmp_path / "a")
    again = build_benchmark(config, tmp_path / "b")
    assert [json.dumps(r, sort_keys=True) for r in first] == [json.dumps(r, sort_keys=True) for r in again]
    assert [r["group"] for r in first] == [g for g in GROUPS for _ in range(2)]
    for r in first:
        assert r["seed_a"] >= 2**31 and r["seed_b"] >= 2**31  # the held-out half: no training shape
        labels_a = {p["label"] for p in r["exemplar"]["parts"]}
        labels_b = {p["label"] for p in r["target"]["parts"]}
        if r["group"] == "same_family":
            assert r["exemplar"]["family"] == r["target"]["family"]
        elif r["group"] == "different_family":
            assert r["exemplar"]["family"] != r["target"]["family"]
        else:
            assert labels_a != labels_b
            lacking = r.get("exemplar_lacks") or r.get("shape_lacks")
            assert lacking and not set(lacking) & (labels_a if "exemplar_lacks" in r else labels_b)
        for p in r["target"]["parts"]:  # the truth is the exemplar's material where the label matches
            if p["source"] == "label":
                assert p["material_id"] in {
                    q["material_id"] for q in r["exemplar"]["parts"] if q["label"] == p["label"]
                }
    pair = tmp_path / "a" / first[0]["pair_id"]
    assert {f.name for f in pair.iterdir()} >= {
        "photo.png",
        "photo_labels.png",
        "photo_mirrored.png",
        "photo_unseen_light.png",
        "shape.glb",
    }


def test_part_metrics_score_a_perfect_and_a_wrong_assignment():
    D = np.array([[0.0, 10.0, 40.0], [10.0, 0.0, 40.0], [40.0, 40.0, 0.0]])
    category = np.array([0, 0, 1])
    perfect = summarise([part_scores([0, 1, 2], [0, 1, 2], D, category)], 30.0)
    assert (perfect["mat_acc"], perfect["cat_acc"], perfect["mat_dis"]) == (100.0, 100.0, 0.0)
    wrong = summarise(
        [part_scores([1, 0, 0], [0, 1, None], D, category)], 30.0
    )  # None: no truth, not counted
    assert (wrong["parts"], wrong["mat_acc"], wrong["cat_acc"], wrong["mat_dis"]) == (2, 0.0, 100.0, 10.0)
    assert wrong["mat_dis_norm"] == pytest.approx(10 / 30, abs=1e-3)


def test_frechet_and_lab_distances():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(400, 8)), rng.normal(size=(400, 8))
    assert frechet_distance(a, b) < 0.5  # two samples of one distribution
    assert frechet_distance(a, b + 2.0) == pytest.approx(32.0, rel=0.1)  # mean shift of 2 in 8 dims
    image = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
    mask = np.ones((16, 16), bool)
    assert lab_distance(image, image, mask) == 0.0
    assert lab_distance(image, 255 - image, mask) > 20


def test_alignment_moves_the_projection_onto_the_silhouette():
    parts = np.full((96, 96), -1, np.int64)
    parts[20:60, 30:50] = 0  # a back
    parts[60:70, 25:55] = 1  # a seat
    parts[70:90, 27:30] = 2  # a leg
    shifted = np.full_like(parts, -1)
    shifted[:, 6:] = parts[:, :-6]  # the photo's object sits 6 px to the right
    aligned = align_parts(parts, shifted >= 0)
    on = shifted >= 0
    assert ((aligned >= 0) == on).all()
    assert (aligned[on] == shifted[on]).mean() > 0.9
    assert (parts[on] == shifted[on]).mean() < 0.8  # without alignment many pixels are wrong


def test_tmt_eval_end_to_end_writes_the_results_page(tmp_path):
    docs = tmp_path / "docs"
    docs.mkdir()
    real = fake_real()  # what an earlier ``tmt eval --real`` saved: kept, and its section shown
    (docs / "results.json").write_text(json.dumps({"real": real, "table1": "stale"}))
    code = main(
        [
            "eval",
            "--pairs-per-group",
            "1",
            "--data",
            str(tmp_path / "bench"),
            "--docs",
            str(docs),
            "--runs",
            str(tmp_path / "no-runs"),
        ]
    )
    assert code == 0
    figures = json.loads((docs / "results.json").read_text())
    assert figures["meta"]["pairs"] == 9
    sha = hashlib.sha256((REPO / "models" / "material.onnx").read_bytes()).hexdigest()
    assert figures["meta"]["models"]["material"] == sha
    # Without the ablation checkpoints their rows say so; the committed models' rows are measured.
    assert set(figures["meta"]["missing"]) == {
        "material_setting1",
        "material_setting2",
        "material_exemplar_nolc",
        "material_exemplar",
        "material_projection_nolc",
    }
    assert figures["table1"]["setting1"]["mat_acc"] is None
    for row in ("setting3", "setting3_256", "colour_nn", "most_common"):  # setting3_256: the committed material_256
        assert figures["table1"][row]["parts"] > 0
    assert figures["table2"]["exemplar_pair"]["before"]["parts"] > 0
    assert figures["table2"]["exemplar_pair"]["finetuned_lc"]["mat_acc"] is None
    # the committed projection predictor fine-tuned with L_c is measured without any run
    assert figures["table2"]["projection_pair"]["finetuned_lc"]["parts"] > 0
    everything = figures["table3"]["all"]
    assert set(everything) == {
        "ours", "ours_library_colours", "photoshape", "photoshape_plus", "photoshape_plus_pretrained", "colour_nn",
        "most_common",
    }
    for row in everything.values():
        assert row["parts"] > 0 and 0 <= row["cat_acc"] <= 100 and row["image_l2_lab"] > 0
    # the colour match changes the result's colours, not its materials
    untinted = everything["ours_library_colours"]
    assert untinted["mat_acc"] == everything["ours"]["mat_acc"]
    assert untinted["image_l2_lab"] != everything["ours"]["image_l2_lab"]
    assert set(figures["fid"]) == set(everything)
    assert len(figures["failures"]) == 6 and all(f["why"] for f in figures["failures"])
    page = (docs / "results.md").read_text()
    assert figures["meta"]["commit"][:12] in page and "not available" in page
    assert figures["real"] == real and page.count("## Real photos") == 1
    for png in ("table1", "table2", "table3", "robustness", "gallery"):
        data = (docs / "results" / f"{png}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
