"""``tmt data build``: every promised file, a split by shape, resumable, deterministic."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from tmt.data.assign import MATERIAL_CATEGORIES, assign_materials, category_support, material_group
from tmt.data.build import BuildConfig, build_dataset
from tmt.labels import vocabulary

VIEW_FILES = ("color.png", "label.png", "depth.png", "mask.png", "camera.json")


@pytest.fixture(scope="module")
def small_build(tmp_path_factory, library):
    out = tmp_path_factory.mktemp("data")
    config = BuildConfig("chair", shapes=4, views=2, seed=3, size=96, test_every=2)
    summary = build_dataset(config, out, library=library)
    return config, out, summary


def test_build_writes_every_promised_file(small_build, library):
    config, out, summary = small_build
    assert summary["built"] == 4 and summary["views"] == 8
    vocab = vocabulary("chair")
    for index in range(config.shapes):
        shape_dir = out / config.shape_id(index)
        assert (shape_dir / "shape.glb").stat().st_size > 0
        assignment = json.loads((shape_dir / "assignment.json").read_text())
        assert assignment and all(0 <= a["material_id"] < len(library.specs) for a in assignment.values())
        assigned_ids = {a["label_id"] for a in assignment.values()}
        for view in range(config.views):
            for suffix in VIEW_FILES:
                assert (shape_dir / f"{view:02d}_{suffix}").exists(), f"{shape_dir}/{view:02d}_{suffix}"
            labels = cv2.imread(str(shape_dir / f"{view:02d}_label.png"), cv2.IMREAD_UNCHANGED)
            mask = cv2.imread(str(shape_dir / f"{view:02d}_mask.png"), cv2.IMREAD_UNCHANGED)
            depth = cv2.imread(str(shape_dir / f"{view:02d}_depth.png"), cv2.IMREAD_UNCHANGED)
            color = cv2.imread(str(shape_dir / f"{view:02d}_color.png"), cv2.IMREAD_UNCHANGED)
            assert labels.shape == mask.shape == depth.shape == (96, 96)
            assert depth.dtype == np.uint16 and color.shape[:2] == (96, 96)
            present = set(np.unique(labels).tolist()) - {0}
            assert present and present <= assigned_ids  # only labels of the shape's own parts
            assert all(vocab.kinds[i - 1] == "leaf" for i in present)
            assert ((labels > 0) == (mask > 0)).all()
            assert ((depth > 0) == (mask > 0)).all()
            camera = json.loads((shape_dir / f"{view:02d}_camera.json").read_text())
            assert {"azimuth_deg", "elevation_deg", "distance", "fov_deg"} <= camera["camera"].keys()


def test_split_is_by_shape(small_build):
    _, out, summary = small_build
    split = json.loads((out / "split.json").read_text())
    assert split["train"] and split["test"]
    assert not set(split["train"]) & set(split["test"])
    assert summary["train"] + summary["test"] == 4


def test_build_resumes_and_is_deterministic(small_build, library):
    config, out, _ = small_build
    victim = out / config.shape_id(1)
    before = (victim / "01_color.png").read_bytes()
    (victim / "done.json").unlink()
    (victim / "01_color.png").unlink()
    summary = build_dataset(config, out, library=library)
    assert summary["built"] == 1 and summary["resumed"] == 3
    assert (victim / "01_color.png").read_bytes() == before


def test_grouped_assignment_shares_materials(library):
    rng = np.random.default_rng(0)
    labels = ["chair/chair_base/regular_leg_base/leg"] * 4 + ["chair/chair_seat/seat_surface/seat_single_surface"]
    for _ in range(20):
        mats = assign_materials("chair", labels, library, rng)
        assert len(set(mats[:4])) == 1  # all legs share one material
        assert library.specs[mats[4]].category in MATERIAL_CATEGORIES
    assert material_group("bed", "bed/bed_unit/bed_sleep_area/pillow") == "pillow"


@pytest.mark.parametrize("category", ["chair", "table", "bed"])
def test_each_group_draws_exactly_the_categories_its_support_names(category, library):
    """The service trusts ``category_support`` to say what the world never does (legs are never fabric): over many
    draws on every leaf label, each group's materials fall in its support and cover all of it."""
    leaves = list(vocabulary(category).leaves)
    rng = np.random.default_rng(1)
    drawn: dict[str, set[str]] = {}
    for _ in range(300):
        labels = list(rng.choice(leaves, size=6, replace=False))
        for label, material in zip(labels, assign_materials(category, labels, library, rng)):
            drawn.setdefault(material_group(category, label), set()).add(library.specs[material].category)
    assert drawn and all(drawn[g] == set(category_support(category, g)) for g in drawn), drawn
    assert category_support("chair", "frame") == ("wood", "metal", "plastic")
    assert category_support("bed", "mattress") == ("fabric",)


def test_cli_refuses_a_mismatched_resume(small_build):
    _, out, _ = small_build
    proc = subprocess.run(
        [sys.executable, "-m", "tmt.cli", "data", "build", "--category", "table", "--shapes", "1", "--out", str(out)],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert "manifest.json" in proc.stderr and "Traceback" not in proc.stderr


def test_one_family_build_dresses_upholstered_seating_as_one_cover(tmp_path, library):
    """``--family armchair``: every shape is upholstered seating, whose seat base, back frame, arms and
    cushions share one material (a sofa is covered all over), while its legs are drawn apart."""
    config = BuildConfig("chair", shapes=6, views=1, seed=5, size=64, test_every=3, family="armchair")
    build_dataset(config, tmp_path, library=library)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["family"] == "armchair"
    for index in range(config.shapes):
        shape_dir = tmp_path / config.shape_id(index)
        assert json.loads((shape_dir / "done.json").read_text())["family"] == "armchair"
        assignment = json.loads((shape_dir / "assignment.json").read_text()).values()
        cover = {a["material_id"] for a in assignment if material_group("chair", a["label"]) == "upholstery"}
        leaves = {a["label"].split("/")[-1] for a in assignment}
        assert {"seat_holistic_frame", "back_holistic_frame", "seat_single_surface"} <= leaves
        assert len(cover) == 1


def test_padded_parts_are_covered_in_fabric_or_leather(library):
    """Cushions are fabric or leather, never the smooth coloured plastic that taught the material network
    that velvet is plastic; hard seats of the same label still take any upholstery material."""
    from tmt.data.assign import is_padded
    from tmt.shapes import generate_shape

    covers, hard = set(), set()
    for seed in range(60):
        shape = generate_shape("chair", seed)
        padded = [is_padded(p.name) for p in shape.parts]
        mats = assign_materials("chair", [p.label for p in shape.parts], library, np.random.default_rng(seed), padded)
        for part, soft, m in zip(shape.parts, padded, mats):
            if material_group("chair", part.label) == "upholstery":
                (covers if soft else hard).add(library.specs[m].category)
    assert covers == {"fabric", "leather"}
    assert hard - {"fabric", "leather"}  # slab seats and hard back panels: wood and plastic too


def test_cli_refuses_an_unknown_family(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "tmt.cli", "data", "build", "--category", "chair", "--shapes", "1",
         "--family", "ottoman", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert "'ottoman'" in proc.stderr and "armchair" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
