"""The assignment rule on region predictions: the part's category first, then its material."""

from __future__ import annotations

import numpy as np

from services.assign import EXEMPLAR_PAIR, RegionPrediction, assign_parts

LEG = "chair/chair_base/regular_leg_base/leg"
SEAT = "chair/chair_seat/seat_surface/seat_single_surface"
WOOD, METAL = 2, 3
# Six materials: four woods, one cast iron, one fabric.
CATEGORY = np.array([WOOD, WOOD, WOOD, WOOD, METAL, 1])


def _legs_probs() -> np.ndarray:
    """0.6 spread over four woods, 0.3 on one cast iron: the legs are most likely wood."""
    return np.array([0.15, 0.15, 0.16, 0.14, 0.3, 0.1])


def test_a_part_takes_its_most_probable_category_then_that_categorys_best_material():
    regions = {LEG: [RegionPrediction(_legs_probs(), 40)], SEAT: [RegionPrediction(np.eye(6)[5], 400)]}
    parts = [("leg_0", LEG), ("seat", SEAT)]
    legs, seat = assign_parts("chair", parts, regions, {}, top_k=3, material_category=CATEGORY)
    assert legs.material_id == 2 and CATEGORY[legs.material_id] == WOOD and legs.source == EXEMPLAR_PAIR
    assert legs.confidence == 0.16
    assert [m for m, _ in legs.alternatives] == [4, 0, 1]  # the others, most probable first, the chosen left out
    assert seat.material_id == 5
    # Without the categories the single most probable material wins: the cast iron.
    legs_alone = assign_parts("chair", parts, regions, {}, top_k=3)[0]
    assert legs_alone.material_id == 4 and [m for m, _ in legs_alone.alternatives] == [2, 0, 1]
