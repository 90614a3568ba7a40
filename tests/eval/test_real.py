"""``tmt eval --real``: the part groups, the manifest's checks, the colour error, and a small run of
real photos through the pipeline that writes its part of the results."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from tests.integration.stack import REPO
from tmt.cli import main
from tmt.eval.groups import GROUPS, part_group
from tmt.eval.real import HELD_OUT, choose_shapes, colour_error, group_category, shape_pool
from tmt.eval.real_report import HEADING, LIKE_HEADING, replace_section, section, summarise_real
from tmt.labels import CATEGORIES, vocabulary
from tmt.shapes import FAMILIES, generate_shape


@pytest.mark.parametrize(
    ("category", "path", "group"),
    [
        ("chair", "chair/chair_back/back_frame/back_frame_vertical_bar", "chair_back"),
        ("chair", "chair/chair_head/headrest", "chair_back"),
        ("chair", "chair/chair_arm", "chair_arm"),
        ("chair", "chair/chair_arm/arm_sofa_style", "chair_arm"),
        ("chair", "chair/chair_base/star_leg_base/star_leg_set/caster/wheel", "chair_base"),
        ("chair", "chair/chair_seat", "chair_seat"),
        ("chair", "chair/chair_seat/seat_surface/seat_single_surface", "chair_seat"),
        ("chair", "chair/footrest/chair_seat/seat_surface", None),
        ("chair", "chair", None),
        ("table", "table/regular_table/tabletop/tabletop_surface/glass", "tabletop"),
        ("table", "table/game_table/pool_table/tabletop/tabletop_frame/bar", "tabletop"),
        ("table", "table/regular_table/table_base/drawer_base/tabletop_connector", "table_base"),
        ("table", "table/regular_table/table_base/regular_leg_base/leg", "table_base"),
        ("table", "table/picnic_table/regular_table/table_base/regular_leg_base/leg", "table_base"),
        ("table", "table/picnic_table/bench", None),
        ("table", "table/game_table/ping_pong_table/ping_pong_net", None),
        ("table", "table/regular_table", None),
        ("bed", "bed/bed_unit/bed_sleep_area/mattress", "bed_sleep_area"),
        ("bed", "bed/bed_unit/bed_sleep_area/pillow", "bed_sleep_area"),
        ("bed", "bed/bed_unit/bed_frame/headboard", "bed_frame"),
        ("bed", "bed/bed_unit/bed_frame/bed_frame_base/regular_leg_base/leg", "bed_frame"),
        ("bed", "bed/ladder/rung", "bed_frame"),
        ("bed", "bed", None),
    ],
)
def test_part_group_of_label_paths(category, path, group):
    assert path in vocabulary(category)
    assert part_group(category, path) == group


def test_every_label_has_a_group_of_its_category_and_generated_shapes_have_the_main_ones():
    for category in CATEGORIES:
        groups = {part_group(category, p) for p in vocabulary(category).paths}
        assert groups - {None} == set(GROUPS[category])
    with pytest.raises(ValueError):
        part_group("chair", "table/regular_table/tabletop")
    main_groups = {"chair": {"chair_back", "chair_seat", "chair_base"}, "table": set(GROUPS["table"])}
    main_groups["bed"] = set(GROUPS["bed"])
    for category, families in FAMILIES.items():
        for family in families:
            shape = generate_shape(category, HELD_OUT, family=family)
            assert {part_group(category, p.label) for p in shape.parts} >= main_groups[category], family


def test_shapes_are_chosen_for_the_labelled_groups():
    pool = shape_pool("chair", size=16)
    assert all(s.seed >= HELD_OUT for s in pool)
    with_arms = choose_shapes(pool, {"chair_arm", "chair_seat"}, 2)
    assert all("chair_arm" in s.groups for s in with_arms)
    plain = choose_shapes(pool, {"chair_seat"}, 2)
    assert [s.seed for s in plain] == [HELD_OUT, HELD_OUT + 1]  # every chair has a seat: the first seeds


def test_colour_error_and_group_category():
    rng = np.random.default_rng(0)
    photo = rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)
    where = np.zeros((32, 32), bool)
    where[4:20, 4:20] = True
    assert colour_error(photo, photo, where) == pytest.approx(0.0, abs=1e-6)
    red, blue = np.zeros_like(photo), np.zeros_like(photo)
    red[..., 0], blue[..., 2] = 200, 200
    assert colour_error(red, blue, where) > 40
    assert colour_error(red, blue, np.zeros_like(where)) is None  # the group is not in view
    assert group_category(["wood", "fabric", "fabric"], [5.0, 2.0, 2.0]) == "wood"
    assert group_category(["wood", "fabric", "fabric"], [3.0, 2.0, 2.0]) == "fabric"


def _group(group, label, predicted, error, library=None):
    right = predicted == label
    return {
        "group": group,
        "label": label,
        "colour": "",
        "predicted": predicted,
        "right": right,
        "ciede2000": error,
        "ciede2000_library": library,
    }


def fake_real() -> dict:
    """Real-photo figures as ``tmt eval --real`` writes them, from two made-up transfers."""
    records = [
        {
            "image": "a.jpg",
            "entry": 0,
            "category": "chair",
            "groups": [_group("chair_seat", "leather", "leather", 8.0, 11.0)],
        },
        {
            "image": "b.jpg",
            "entry": 1,
            "category": "bed",
            "error": "photo_no_object",
            "groups": [_group("bed_frame", "wood", None, None)],
        },
    ]
    meta = {
        "command": "tmt eval --real",
        "date": "2026-01-01",
        "wall_s": 6.0,
        "commit": "0" * 40,
        "dirty": False,
    }
    meta |= {"images": 2, "entries": 3, "manifest": "m.json", "skipped": ["c"], "shapes_per_photo": 1}
    return summarise_real(records, meta | {"seed_pool": [HELD_OUT, HELD_OUT + 23]})


def test_pooled_figures_and_the_section_replace_an_earlier_one():
    real = fake_real()
    assert real["overall"] == {
        "groups": 2,
        "right": 1,
        "right_pct": 50.0,
        "ciede2000_mean": 8.0,
        "colour_groups": 1,
        "ciede2000_library_mean": 11.0,
    }
    assert list(real["by_category"]) == ["chair", "bed"] and list(real["by_material"]) == ["leather", "wood"]
    assert real["confusion"]["wood"]["none"] == 1 and real["confusion"]["leather"]["leather"] == 1
    assert real["transferred"]["groups"] == 1 and real["refused"] == {"b.jpg": "photo_no_object"}
    page = "# Results\n\n## Table 1\n\nkeep\n\n## Real photos\n\nold figures\n\n## Gallery\n\nkept too\n"
    text = replace_section(page, section(real))
    assert text.count(HEADING) == 1 and "old figures" not in text
    assert text.index("keep") < text.index(HEADING) < text.index("## Gallery") < text.index("kept too")
    assert "| **all** | 2 | 50.0% | 8.0 | 11.0 | 1 |" in text
    appended = replace_section("# Results\n", section(real))
    assert appended.startswith("# Results\n\n## Real photos\n")


def test_the_section_names_models_that_differ_from_the_tables():
    """A model retrained after the tables were measured (say, the object mask): the real set's
    figures are its, the tables' are the older one's, and the page says which."""
    real = fake_real()
    real["meta"]["models"] = {"object_mask": "a" * 64, "pose": "c" * 64, "only_here": "d" * 64}
    same = section(real, {"object_mask": "a" * 64, "pose": "c" * 64})
    assert not any("other versions" in line for line in same)
    differing = "\n".join(section(real, {"object_mask": "b" * 64, "pose": "c" * 64}))
    assert f"`object_mask` `{'a' * 12}` (`{'b' * 12}`)" in differing
    assert "`pose`" not in differing and "only_here" not in differing


@pytest.mark.parametrize(
    ("content", "named"),
    [
        (None, "manifest.json"),  # no file
        ("{not json", "manifest.json"),
        ('{"entries": 3}', "manifest.json"),
        ('[{"file": "x.jpg", "kind": "photo", "category": "sofa", "groups": {}}]', "manifest.json"),
        (
            '[{"file": "x.jpg", "kind": "photo", "category": "chair", "groups": {"tabletop": {"material": "wood"}}}]',
            "manifest.json",
        ),
        (
            '[{"file": "x.jpg", "kind": "photo", "category": "chair", "groups": {"chair_seat": {"material": "velvet"}}}]',
            "manifest.json",
        ),
        (
            '[{"file": "x.jpg", "kind": "photo", "category": "chair", "groups": {}, "like": ["ottoman"]}]',
            "manifest.json",
        ),  # a look-alike family the category does not have
        (
            '[{"file": "x.jpg", "kind": "photo", "category": "chair", "groups": {}}]',
            "x.jpg",
        ),  # a listed photo is missing
    ],
)
def test_a_missing_or_malformed_manifest_is_refused(tmp_path, capsys, content, named):
    manifest = tmp_path / "manifest.json"
    if content is not None:
        manifest.write_text(content)
    code = main(["eval", "--real", "--manifest", str(manifest), "--docs", str(tmp_path / "docs")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and named in err and "[manifest_" in err
    assert not (tmp_path / "docs").exists()


def test_tmt_eval_real_writes_its_results_and_keeps_the_rest(tmp_path, capsys):
    photos = tmp_path / "real" / "photos"
    photos.mkdir(parents=True)
    shutil.copy(REPO / "samples" / "exemplar.jpg", photos / "armchair.jpg")
    Image.open(photos / "armchair.jpg").transpose(Image.Transpose.FLIP_LEFT_RIGHT).save(
        photos / "render_0.png"
    )
    leather, steel = {"material": "leather", "colour": "brown"}, {"material": "metal", "colour": "grey"}
    entries = [
        {"file": "photos/armchair.jpg", "kind": "photo", "category": "chair", "object": "armchair", "like": ["armchair"]},
        {
            "file": None,
            "kind": "asset",
            "category": "chair",
            "object": "rendered",
            "renders": ["photos/render_0.png"],
        },
        {"file": None, "kind": "asset", "category": "table", "object": "not rendered", "groups": {}},
    ]
    entries[0]["groups"] = {"chair_back": leather, "chair_seat": leather, "chair_base": steel}
    entries[1]["groups"] = {"chair_seat": leather, "chair_arm": leather}
    manifest = tmp_path / "real" / "manifest.json"
    manifest.write_text(json.dumps(entries))
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "results.json").write_text(json.dumps({"table1": {"setting3": {"cat_acc": 50.0}}}))
    (docs / "results.md").write_text("# Results\n\n## Table 1\n\nsynthetic\n\n## Real photos\n\nstale\n")

    code = main(
        ["eval", "--real", "--manifest", str(manifest), "--shapes-per-photo", "1", "--docs", str(docs)]
    )
    assert code == 0
    figures = json.loads((docs / "results.json").read_text())
    assert figures["table1"] == {"setting3": {"cat_acc": 50.0}}  # the rest is kept
    real = figures["real"]
    keys = {
        "meta",
        "overall",
        "transferred",
        "by_category",
        "by_group",
        "by_material",
        "confusion",
        "refused",
    }
    assert (
        set(real) == keys | {"transfers", "like"}
        and real["refused"] == {}
        and real["transferred"] == real["overall"]
    )
    # The second protocol: the photo whose entry names look-alike families on a held-out shape of one,
    # the entry that names none on the category's pool as before.
    like = real["like"]
    assert set(like) == keys | {"transfers"} and len(like["transfers"]) == 2
    assert like["transfers"][0]["shape_family"] == "armchair" and like["transfers"][0]["shape_seed"] >= HELD_OUT
    assert like["transfers"][1]["shape_seed"] == real["transfers"][1]["shape_seed"]
    assert like["overall"]["groups"] == 5
    assert (real["meta"]["images"], real["meta"]["entries"], real["meta"]["skipped"]) == (
        2,
        3,
        ["not rendered"],
    )
    assert len(real["transfers"]) == 2 and all(t["shape_seed"] >= HELD_OUT for t in real["transfers"])
    assert real["transfers"][1]["shape_family"] in ("armchair", "swivel", "rocking")  # a shape with arms
    overall = real["overall"]
    assert overall["groups"] == 5 and 0 <= overall["right_pct"] <= 100
    assert overall["colour_groups"] >= 3 and 0 < overall["ciede2000_mean"] < 100
    assert 0 < overall["ciede2000_library_mean"] < 100
    assert set(real["by_group"]) == {"chair_back", "chair_seat", "chair_arm", "chair_base"}
    assert real["by_group"]["chair_seat"]["groups"] == 2
    assert sum(sum(row.values()) for row in real["confusion"].values()) == 5
    assert set(real["meta"]["models"]) >= {"pose", "translation_chair"}
    page = (docs / "results.md").read_text()
    assert "synthetic" in page and "stale" not in page and page.count(HEADING) == 1
    assert LIKE_HEADING in page
    for name in ("real_gallery.png", "real_gallery_like.png"):
        png = (docs / "results" / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    out = capsys.readouterr().out
    assert f"{overall['groups']} part groups: {overall['right_pct']}% right" in out and "CIEDE2000" in out


@pytest.mark.parametrize("folder", ["photos", "renders"])
def test_every_committed_image_names_its_source_and_licence_beside_it(folder):
    directory = REPO / "tests" / "data" / "real" / folder
    sources = (directory / "SOURCES.md").read_text()
    images = sorted(p.name for p in directory.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".webp"))
    assert images
    for name in images:
        row = next((line for line in sources.splitlines() if f"`{name}`" in line), None)
        assert row is not None, f"{folder}/{name} is not in {folder}/SOURCES.md"
        assert any(licence in row for licence in ("CC0", "CC-BY", "CC BY", "public domain")), row


def test_the_gallery_shows_every_photo_and_one_render_of_each_asset():
    from tmt.eval.real import Transfer
    from tmt.eval.real_report import gallery_rows

    def transfers(image, entry, kind):
        return [Transfer({"image": image, "entry": entry, "kind": kind}, np.zeros((2, 2, 3), np.uint8), None)] * 2

    listed = transfers("photos/a.jpg", 0, "photo") + transfers("photos/b.jpg", 1, "photo")
    for entry, asset in ((2, "chair"), (3, "sofa")):
        for k in range(5):
            listed += transfers(f"renders/{asset}_{k}.jpg", entry, "asset")
    rows = gallery_rows(listed)
    assert [row[0].record["image"] for row in rows] == ["photos/a.jpg", "photos/b.jpg", "renders/chair_0.jpg", "renders/sofa_0.jpg"]
    assert all(len(row) == 2 for row in rows)  # both shapes of each image
