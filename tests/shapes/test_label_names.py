"""Part labels and categories from the names DCC tools and asset stores give nodes, meshes and materials."""

from __future__ import annotations

import pytest

from tmt.data.assign import material_group
from tmt.labels import vocabulary
from tmt.labels.names import WORD_RULES, category_from_names, label_from_name, words


def test_words_ignore_case_separators_numbering_and_plurals():
    assert words("Seat_Cushions.001") == ["seat", "cushion"]
    assert words("BackRest-2") == ["back", "rest"]
    assert words("GlamVelvetSofa_feet") == ["glam", "velvet", "sofa", "foot"]
    assert words("TABLE TOP #3") == ["table", "top"]
    assert words("shelves") == ["shelf"]


@pytest.mark.parametrize(
    ("category", "name", "group"),
    [
        ("chair", "Seat_Cushion.001", "upholstery"),
        ("chair", "BackRest", "upholstery"),
        ("chair", "back rest", "upholstery"),
        ("chair", "Armrest_L", "frame"),
        ("chair", "GlamVelvetSofa_legs", "frame"),
        ("chair", "Feet", "frame"),
        ("chair", "caster_wheel_3", "hardware"),
        ("table", "TableTop", "top"),
        ("table", "desk_top", "top"),
        ("table", "Drawer_02", "cabinet"),
        ("table", "Legs", "frame"),
        ("table", "apron", "frame"),
        ("bed", "Headboard", "headboard"),
        ("bed", "Mattress", "mattress"),
        ("bed", "pillows", "pillow"),
        ("bed", "Duvet", "blanket"),
        ("bed", "bed_frame", "frame"),
    ],
)
def test_names_people_use_give_the_right_material_group(category, name, group):
    label = label_from_name(category, name)
    assert label is not None, name
    assert material_group(category, label) == group


def test_partnet_paths_still_win_and_unknown_names_give_none():
    assert label_from_name("chair", "chair_seat/seat_support") == "chair/chair_seat/seat_support"
    assert label_from_name("chair", "leg_2") == "chair/chair_base/regular_leg_base/leg"
    assert label_from_name("chair", "SheenChair_fabric") is None
    assert label_from_name("table", "Object_12") is None


def test_every_rule_targets_a_label_of_its_vocabulary():
    for category, rules in WORD_RULES.items():
        vocab = vocabulary(category)
        for _words, label in rules:
            assert label in vocab, label


def test_category_from_names():
    assert category_from_names(["GlamVelvetSofa_fabric", "GlamVelvetSofa_legs"]) == "chair"
    assert category_from_names(["CoffeeTable"]) == "table"
    assert category_from_names(["bunk_bed_frame"]) == "bed"
    assert category_from_names(["Object_1", "Object_2"]) is None
    assert category_from_names(["chair", "table"]) is None  # ambiguous: ask something else
