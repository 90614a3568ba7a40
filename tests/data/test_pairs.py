"""``tmt data pairs``: every promised file, A's materials on B's matched labels, disjoint test seeds, resume, determinism."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tmt.data.assign import material_group
from tmt.data.pairs import DONE_FILE, IMAGE_FILES, PairsConfig, build_pairs

SIZE = 64


@pytest.fixture(scope="module")
def pairs_build(tmp_path_factory, library):
    out = tmp_path_factory.mktemp("pairs")
    config = PairsConfig("chair", pairs=4, seed=11, size=SIZE, test_every=2)
    summary = build_pairs(config, out, library=library)
    return config, out, summary


def _read(path):
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image is not None, path
    return image


def test_pairs_write_every_promised_file(pairs_build):
    config, out, summary = pairs_build
    assert summary["built"] == 4 and summary["pairs_per_second"] > 0
    for index in range(config.pairs):
        d = out / config.pair_id(index)
        for name in (*IMAGE_FILES, DONE_FILE):
            assert (d / name).exists(), d / name
        p_c, o_c = _read(d / "P_c.png"), _read(d / "O_c.png")
        p_s, o_s = _read(d / "P_s.png"), _read(d / "O_s.png")
        p_mask, o_mask = _read(d / "P_mask.png"), _read(d / "O_mask.png")
        assert p_c.shape == o_c.shape == (SIZE, SIZE, 3)
        assert p_s.shape == o_s.shape == p_mask.shape == o_mask.shape == (SIZE, SIZE)
        assert ((p_s > 0) == (p_mask > 0)).all() and ((o_s > 0) == (o_mask > 0)).all()
        assert set(np.unique(p_mask)) <= {0, 255}
        record = json.loads((d / DONE_FILE).read_text())
        # Cropped around its own object: the object fills most of the square (margin 8 % per side).
        for mask in (p_mask, o_mask):
            ys, xs = np.nonzero(mask)
            assert max(ys.max() - ys.min(), xs.max() - xs.min()) + 1 >= 0.7 * SIZE
        assert set(np.unique(p_s)) - {0} <= set(record["exemplar_label_ids"])
        assert set(np.unique(o_s)) - {0} <= set(record["target_label_ids"])
        for key in (
            "camera",
            "target_camera",
            "light_rig",
            "background",
            "exemplar",
            "target",
            "matched_label_ids",
        ):
            assert key in record
        assert {"seed", "family", "parts"} <= record["exemplar"].keys()


def test_target_takes_exemplar_materials_on_matched_labels(pairs_build):
    config, out, _ = pairs_build
    sources = set()
    for index in range(config.pairs):
        record = json.loads((out / config.pair_id(index) / DONE_FILE).read_text())
        a_by_label = {p["label"]: p["material_id"] for p in record["exemplar"]["parts"].values()}
        a_groups = {material_group("chair", lab) for lab in a_by_label}
        matched = set()
        for part in record["target"]["parts"].values():
            sources.add(part["source"])
            if part["label"] in a_by_label:
                assert part["source"] == "label" and part["material_id"] == a_by_label[part["label"]]
                matched.add(part["label_id"])
            elif material_group("chair", part["label"]) in a_groups:
                assert part["source"] == "group"
                group = material_group("chair", part["label"])
                assert part["material_id"] in {
                    m for lab, m in a_by_label.items() if material_group("chair", lab) == group
                }
            else:
                assert part["source"] == "own"
        assert matched == set(record["matched_label_ids"])
    assert "label" in sources


def test_split_by_index_with_disjoint_shape_seeds(pairs_build):
    config, out, summary = pairs_build
    split = json.loads((out / "split.json").read_text())
    assert split["test"] == [config.pair_id(1), config.pair_id(3)] and summary["test"] == 2
    for pid in split["train"] + split["test"]:
        record = json.loads((out / pid / DONE_FILE).read_text())
        for role in ("exemplar", "target"):
            seed = record[role]["seed"]
            assert (seed >= 2**31) == (pid in split["test"])


def test_resume_skips_complete_pairs(pairs_build, library):
    config, out, _ = pairs_build
    again = build_pairs(config, out, library=library)
    assert again["built"] == 0 and again["resumed"] == 4
    (out / config.pair_id(2) / DONE_FILE).unlink()
    before = (out / config.pair_id(0) / "P_c.png").stat().st_mtime_ns
    third = build_pairs(config, out, library=library)
    assert third["built"] == 1
    assert (out / config.pair_id(0) / "P_c.png").stat().st_mtime_ns == before
    with pytest.raises(Exception, match="other settings"):
        build_pairs(PairsConfig("chair", pairs=4, seed=12, size=SIZE, test_every=2), out, library=library)


def test_pairs_are_deterministic(pairs_build, tmp_path, library):
    config, out, _ = pairs_build
    other = PairsConfig("chair", pairs=2, seed=config.seed, size=SIZE, test_every=2)
    build_pairs(other, tmp_path, library=library)
    for index in range(2):
        a, b = out / config.pair_id(index), tmp_path / other.pair_id(index)
        for name in IMAGE_FILES:
            assert np.array_equal(_read(a / name), _read(b / name)), name
        assert json.loads((a / DONE_FILE).read_text()) == json.loads((b / DONE_FILE).read_text())
