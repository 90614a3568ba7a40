"""The committed spec: counts, ids, names, per-category extras, reproducibility from the seed."""

from collections import Counter

from tmt.materials.spec import (
    CATEGORIES,
    DEFAULT_SEED,
    SPEC_PATH,
    load_spec,
    make_spec,
    spec_sha256,
    write_spec,
)


def test_category_counts_and_order():
    specs = load_spec()
    assert CATEGORIES == ("leather", "fabric", "wood", "metal", "plastic")
    assert Counter(s.category for s in specs) == {
        "leather": 76,
        "fabric": 197,
        "wood": 160,
        "metal": 103,
        "plastic": 64,
    }
    # Grouped by category in CATEGORIES order.
    order = [CATEGORIES.index(s.category) for s in specs]
    assert order == sorted(order)


def test_ids_names_tiles():
    specs = load_spec()
    assert [s.id for s in specs] == list(range(600))
    assert len({s.name for s in specs}) == 600
    assert all(s.name.startswith(s.category + "_") for s in specs)
    assert all(s.tile_size_m > 0 for s in specs)


def test_sheen_and_clearcoat():
    specs = load_spec()
    for s in specs:
        if s.category == "fabric":
            assert s.sheen is not None and len(s.sheen["color"]) == 3
            assert 0 <= s.sheen["roughness"] <= 1
        else:
            assert s.sheen is None
    for cat in ("wood", "leather", "plastic"):
        coats = [s.clearcoat for s in specs if s.category == cat and s.clearcoat]
        assert coats, cat
        assert all(0 < c["factor"] <= 1 and 0 < c["roughness"] < 1 for c in coats)
    assert not any(s.clearcoat for s in specs if s.category == "fabric")


def test_committed_spec_regenerates_byte_for_byte(tmp_path):
    path = write_spec(make_spec(DEFAULT_SEED), tmp_path / "spec.json", seed=DEFAULT_SEED)
    assert path.read_bytes() == SPEC_PATH.read_bytes()
    assert spec_sha256(path) == spec_sha256()
    assert len(spec_sha256()) == 64
