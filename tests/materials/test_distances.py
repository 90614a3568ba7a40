"""The committed perceptual distance matrix: invariants, provenance and a re-render check."""

import numpy as np
import pytest

from tmt.materials.library import DISTANCES_PATH, StaleDistancesError, load_library
from tmt.materials.perceptual import distance_table, pairwise_lab_distance, srgb_to_lab
from tmt.materials.spec import CATEGORIES, spec_sha256
from tmt.materials.synth import synthesize


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return load_library(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="module")
def D(lib):
    return lib.distances()


def test_matrix_invariants(D):
    assert D.shape == (600, 600) and D.dtype == np.float32
    np.testing.assert_array_equal(D, D.T)
    assert (np.diag(D) == 0).all()
    assert (D >= 0).all() and np.isfinite(D).all()
    off = D[~np.eye(600, dtype=bool)]
    assert off.min() > 0  # no two materials render identically


def test_checksum_matches_committed_spec():
    with np.load(DISTANCES_PATH) as data:
        assert str(data["spec_sha256"]) == spec_sha256()


def test_stale_checksum_is_refused(lib, tmp_path):
    path = tmp_path / "d.npz"
    np.savez_compressed(path, D=np.zeros((600, 600), np.float32), spec_sha256=np.array("0" * 64))
    with pytest.raises(StaleDistancesError, match="tmt materials distances"):
        lib.distances(path)


def test_within_smaller_than_across(D, lib):
    table = distance_table(D, lib.specs)
    assert table["mean_within"] < table["mean_across"]
    assert set(table["within"]) == set(CATEGORIES)
    assert len(table["pairs"]) == 15
    # Each category is, on average, closer to itself than to the others overall.
    assert table["mean_within"] < table["mean_offdiagonal"] < table["mean_across"]


def test_lab_conversion_reference_values():
    lab = srgb_to_lab(np.array([[255, 255, 255], [0, 0, 0], [255, 0, 0], [128, 128, 128]], np.uint8))
    np.testing.assert_allclose(lab[0], [100, 0, 0], atol=0.05)
    np.testing.assert_allclose(lab[1], [0, 0, 0], atol=0.05)
    np.testing.assert_allclose(lab[2], [53.24, 80.09, 67.20], atol=0.1)
    np.testing.assert_allclose(lab[3], [53.59, 0, 0], atol=0.05)


def test_pairwise_matches_direct_formula():
    rng = np.random.default_rng(0)
    lab = rng.normal(0, 20, (7, 50, 3)).astype(np.float32)
    d = pairwise_lab_distance(lab, block=3)
    direct = np.linalg.norm(lab[:, None] - lab[None], axis=-1).mean(-1)
    np.testing.assert_allclose(d, direct, rtol=1e-5, atol=1e-4)


def test_rerender_matches_committed(D, lib):
    from tmt.materials.perceptual import render_library

    ids = [lib.by_category(c)[k].id for k, c in enumerate(CATEGORIES)] + [lib.by_category("fabric")[-1].id]
    specs = [lib.specs[i] for i in ids]
    # Fresh synthesis (not the cache) at the library's map size, as `materials distances` uses.
    _, lab = render_library(specs, lambda i: synthesize(lib.specs[i], lib.map_size))
    d = pairwise_lab_distance(lab)
    np.testing.assert_allclose(d, D[np.ix_(ids, ids)], atol=0.75)
