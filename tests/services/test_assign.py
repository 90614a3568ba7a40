"""The assignment rule on region predictions: the part's category first, then its material."""

from __future__ import annotations

import numpy as np
import pytest

from services.assign import (
    EXEMPLAR_PAIR,
    PHOTO_PROJECTION,
    PHOTO_SEGMENTATION,
    PROJECTION_PAIR,
    RegionPrediction,
    assign_parts,
)

LEG = "chair/chair_base/regular_leg_base/leg"
SEAT = "chair/chair_seat/seat_surface/seat_single_surface"
WOOD, METAL = 2, 3
# Six materials: four woods, one cast iron, one fabric.
CATEGORY = np.array([WOOD, WOOD, WOOD, WOOD, METAL, 1])


def _legs_probs() -> np.ndarray:
    """0.6 spread over four woods, 0.3 on one cast iron: the legs are most likely wood."""
    return np.array([0.15, 0.15, 0.16, 0.14, 0.3, 0.1])


def _two_parts_one_reading(names: tuple[str, str], label: str, reading: np.ndarray):
    """Two parts under one label that read the same, told apart only by their names."""
    regions = {label: [RegionPrediction(reading, 100)]}
    return assign_parts("chair", [(names[0], label), (names[1], label)], regions, {}, material_category=CATEGORY)


def test_a_part_takes_its_most_probable_category_then_that_categorys_best_material():
    regions = {LEG: [RegionPrediction(_legs_probs(), 40)], SEAT: [RegionPrediction(np.eye(6)[5], 400)]}
    parts = [("leg_0", LEG), ("seat", SEAT)]
    legs, seat = assign_parts("chair", parts, regions, {}, top_k=3, material_category=CATEGORY)
    assert legs.material_id == 2 and CATEGORY[legs.material_id] == WOOD and legs.source == EXEMPLAR_PAIR
    assert legs.confidence == pytest.approx(0.16 / 0.9)  # the 0.1 on fabric dropped: legs are never fabric
    assert [m for m, _ in legs.alternatives] == [4, 0, 1]  # the others, most probable first, the chosen left out
    assert seat.material_id == 5
    # Without the categories the single most probable material wins: the cast iron.
    legs_alone = assign_parts("chair", parts, regions, {}, top_k=3)[0]
    assert legs_alone.material_id == 4 and [m for m, _ in legs_alone.alternatives] == [2, 0, 1]


def _onto(material: int, share: float) -> np.ndarray:
    """``share`` on one material, the rest spread evenly over the others."""
    probs = np.full(6, (1.0 - share) / 5)
    probs[material] = share
    return probs


def test_the_photos_own_segmentation_votes_beside_the_translated_segmentation():
    """P̂_s reads the seat as wood; where the seat really lies at the pose reads a little more fabric than
    wood, and the photo's segmentation finds the seat fabric: the two photo readings carry it."""
    parts = [("seat", SEAT)]
    translated = {SEAT: [RegionPrediction(_onto(0, 0.9), 400)]}
    at_pose = {0: [RegionPrediction(_onto(5, 0.6), 380)]}
    segmented = {SEAT: [RegionPrediction(_onto(5, 0.9), 390)]}
    without = assign_parts("chair", parts, translated, {}, photo_regions=at_pose, material_category=CATEGORY)[0]
    assert CATEGORY[without.material_id] == WOOD
    seat = assign_parts(
        "chair", parts, translated, {}, photo_regions=at_pose, material_category=CATEGORY, segment_regions=segmented
    )[0]
    assert seat.material_id == 5 and seat.source == EXEMPLAR_PAIR


def test_a_label_only_the_photos_segmentation_finds_reads_the_photo_not_the_translated_colour():
    parts = [("seat", SEAT), ("leg_0", LEG)]
    projection = {0: [RegionPrediction(_onto(0, 0.9), 300)], 1: [RegionPrediction(_onto(4, 0.9), 30)]}
    segmented = {SEAT: [RegionPrediction(_onto(5, 0.9), 390)]}
    seat, leg = assign_parts("chair", parts, {}, projection, material_category=CATEGORY, segment_regions=segmented)
    assert seat.material_id == 5 and seat.source == PHOTO_SEGMENTATION
    assert leg.material_id == 4 and leg.source == PROJECTION_PAIR


def test_a_label_only_the_region_at_the_pose_reads_also_hears_the_projection_pair():
    """Neither P̂_s nor the photo's segmentation finds the legs; where the pose puts them lies on the sofa's fabric
    (a little more fabric than metal there), while Ô_c reads them metal: the two together make them metal. Where
    P̂_s has the label, the region at the pose votes beside it and the projection pair stays out."""
    parts = [("seat", SEAT), ("leg_0", LEG)]
    at_pose = {0: [RegionPrediction(_onto(5, 0.9), 380)], 1: [RegionPrediction(_onto(5, 0.45), 40)]}
    projection = {0: [RegionPrediction(_onto(5, 0.9), 300)], 1: [RegionPrediction(_onto(4, 0.9), 30)]}
    seat, leg = assign_parts("chair", parts, {}, projection, photo_regions=at_pose, material_category=CATEGORY)
    assert seat.material_id == 5 and leg.material_id == 4 and leg.source == PHOTO_PROJECTION
    translated = {LEG: [RegionPrediction(_onto(0, 0.6), 30)]}
    leg = assign_parts("chair", parts, translated, projection, photo_regions=at_pose, material_category=CATEGORY)[1]
    blend = (_onto(0, 0.6) + _onto(5, 0.45)) / 2  # P̂_s and the region at the pose, equal shares; no metal vote
    blend[5] = 0.0  # and legs are never fabric (the next test)
    assert leg.material_id == 0 and leg.source == EXEMPLAR_PAIR
    assert leg.confidence == pytest.approx(blend[0] / blend.sum())


def test_legs_read_on_the_cushion_keep_to_what_legs_are_made_of_and_the_seat_does_not():
    """The same reading, 0.6 fabric and 0.3 cast iron, makes a seat fabric and a leg cast iron: in the world the
    networks learnt (and in real furniture) a chair's base is never fabric, while a seat may be anything it looks."""
    reading = np.array([0.0, 0.05, 0.0, 0.05, 0.3, 0.6])
    parts = [("leg_0", LEG), ("seat", SEAT)]
    regions = {LEG: [RegionPrediction(reading, 40)], SEAT: [RegionPrediction(reading, 400)]}
    leg, seat = assign_parts("chair", parts, regions, {}, material_category=CATEGORY)
    assert seat.material_id == 5 and seat.confidence == pytest.approx(0.6)
    assert leg.material_id == 4 and leg.confidence == pytest.approx(0.75)  # 0.3 of the 0.4 left
    assert 5 not in [m for m, p in leg.alternatives if p > 0]
    # A reading with nothing but fabric is kept as it is: every part still gets a material.
    only_fabric = {LEG: [RegionPrediction(np.eye(6)[5], 40)]}
    assert assign_parts("chair", parts[:1], only_fabric, {}, material_category=CATEGORY)[0].material_id == 5


def test_a_cushion_is_fabric_or_leather_whatever_its_label():
    """A part named a cushion is upholstered, even under a frame label (a sofa's seat base cushion): the same
    wood-leaning reading makes a bare frame part wood and the cushion its best fabric or leather."""
    reading = np.array([0.2, 0.2, 0.15, 0.05, 0.15, 0.25])  # woods 0.6, cast iron 0.15, fabric 0.25
    frame = "chair/chair_base/regular_leg_base/bar_stretcher"
    bare, cushion = _two_parts_one_reading(("stretcher", "seat_base_cushion"), frame, reading)
    assert CATEGORY[bare.material_id] == WOOD
    assert cushion.material_id == 5 and cushion.confidence == pytest.approx(1.0)


def test_a_part_its_file_names_after_a_covering_is_upholstered():
    """Furniture files often name the covered part after its material (Khronos' GlamVelvetSofa_fabric): read as
    wood from a poor cut-out, it still comes back its best fabric or leather. A model's name run together with
    a covering word in it names nothing."""
    from services.assign import named_upholstered

    reading = np.array([0.2, 0.2, 0.15, 0.05, 0.15, 0.25])  # woods 0.6, cast iron 0.15, fabric 0.25
    seat = "chair/chair_seat/seat_frame/seat_holistic_frame"
    plain, covered = _two_parts_one_reading(("GlamVelvetSofa_body", "GlamVelvetSofa_fabric"), seat, reading)
    assert CATEGORY[plain.material_id] == WOOD
    assert covered.material_id == 5 and covered.confidence == pytest.approx(1.0)
    assert named_upholstered("Sofa_Leather.001") and named_upholstered("seat-velvet") and named_upholstered("arm cushion")
    assert not named_upholstered("SheenWoodLeatherSofa_wood") and not named_upholstered("GlamVelvetSofa_legs")


def test_a_part_its_file_names_after_a_rigid_material_is_wood_metal_or_plastic():
    """SheenChair's wooden back frame and legs are one part, `SheenChair_wood`, under a back label: read as the
    photo's grey upholstery, it still comes back rigid, the photo choosing among wood, metal and plastic."""
    from services.assign import named_rigid

    reading = np.array([0.05, 0.05, 0.05, 0.05, 0.1, 0.7])  # fabric 0.7, the woods 0.2, cast iron 0.1
    back = "chair/chair_back/back_frame/back_frame_vertical_bar"
    plain, rigid = _two_parts_one_reading(("SheenChair_back", "SheenChair_wood"), back, reading)
    assert plain.material_id == 5
    assert CATEGORY[rigid.material_id] == WOOD  # the rigid category the reading holds most of
    assert named_rigid("legs_metal.001") and named_rigid("Frame-Steel") and not named_rigid("SheenWoodLeatherSofa")


BACK_BAR = "chair/chair_back/back_frame/back_frame_vertical_bar"


def test_a_label_read_on_few_pixels_is_outvoted_by_the_rest_of_its_material_group(monkeypatch):
    """Four legs read cast iron over many pixels; the back's thin frame bars, on 30 pixels that P̂_s put partly on
    the upholstery, lean wood. Legs and back frame are one material group (a chair's frame), which is one metal."""
    from services import assign

    legs, bars = _onto(4, 0.7), 0.55 * np.eye(6)[0] + 0.45 * _onto(4, 0.7)
    regions = {LEG: [RegionPrediction(legs, 400)], BACK_BAR: [RegionPrediction(bars, 30)], SEAT: [RegionPrediction(np.eye(6)[5], 500)]}
    parts = [(f"leg_{i}", LEG) for i in range(4)] + [("bar_0", BACK_BAR), ("bar_1", BACK_BAR), ("seat", SEAT)]
    monkeypatch.setattr(assign, "GROUP_SHARE", 0.0)
    alone = assign_parts("chair", parts, regions, {}, material_category=CATEGORY)
    monkeypatch.setattr(assign, "GROUP_SHARE", 0.5)
    pooled = assign_parts("chair", parts, regions, {}, material_category=CATEGORY)
    assert [CATEGORY[a.material_id] for a in alone[4:6]] == [WOOD, WOOD]  # read alone, the bars are wood
    assert [a.material_id for a in pooled[:6]] == [4] * 6  # with their group, metal like the legs
    assert pooled[6].material_id == 5 and np.allclose(pooled[6].probs, alone[6].probs)  # the seat's group is its own
    # Each label counts once, by its pixels: the legs' four parts do not weigh four times.
    expected = 0.5 * alone[4].probs + 0.5 * (400 * legs + 30 * bars) / 430
    assert np.allclose(pooled[4].probs, expected / expected.sum() * pooled[4].probs.sum())
