"""Legs read off the photo's silhouette (services.silhouette_legs): a sofa's thin legs under its body
get the shape's leg label in P̂_s, and nothing else does."""

from __future__ import annotations

import numpy as np

from services.silhouette_legs import leg_label, thin_legs, with_silhouette_legs
from tmt.labels import vocabulary

LEG = "chair/chair_base/regular_leg_base/leg"
SEAT = "chair/chair_seat/seat_surface"


def _sofa(size: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A wide body on four legs 4 px wide (on even pixels, so each covers whole cells at half size),
    with a thin rail on its top: (mask, legs, rail)."""
    mask = np.zeros((size, size), bool)
    mask[90:170, 20:236] = True  # the body
    legs = np.zeros_like(mask)
    for x in (30, 90, 160, 224):
        legs[170:190, x : x + 4] = True
    rail = np.zeros_like(mask)
    rail[70:90, 120:123] = True  # a thin piece at the top: a back's spindle, not a leg
    return mask | legs | rail, legs, rail


def test_the_thin_pieces_under_the_body_are_its_legs():
    mask, legs, rail = _sofa()
    found = thin_legs(mask)
    assert found[legs].mean() > 0.85  # the legs, nearly every pixel
    assert not found[rail].any()  # not the spindle on top
    assert found.sum() < 1.3 * legs.sum()  # and hardly any of the body
    assert not thin_legs(np.zeros((64, 64), bool)).any()


def test_the_legs_take_the_shapes_leg_label_in_the_translated_segmentation():
    mask, legs, _ = _sofa()
    vocab = vocabulary("chair")
    seat, leg = vocab.id_of(SEAT), vocab.id_of(LEG)
    segmentation = np.where(mask[::2, ::2], seat, 0).astype(np.uint8)  # P̂_s at 128 px: the seat's label everywhere
    out = with_silhouette_legs(segmentation, mask, "chair", [SEAT, LEG])
    leg_cells = legs[::2, ::2]
    assert (out[leg_cells] == leg).mean() > 0.85
    assert (out[~leg_cells] == segmentation[~leg_cells]).all()  # the body keeps P̂_s's labels
    # A shape without a leg part (a sofa on a plinth) keeps P̂_s as it is.
    assert leg_label("chair", [SEAT, "chair/chair_base/foot_base/foot"]) is None
    assert (with_silhouette_legs(segmentation, mask, "chair", [SEAT]) == segmentation).all()



def test_for_the_photos_segmentation_the_leg_label_stays_on_the_legs_alone():
    """The segmenter's stride-4 grid paints a sofa's bottom band as its legs; where the silhouette shows the
    legs, that band is left without a label, so the legs read the legs' own pixels."""
    mask, legs, _ = _sofa()
    vocab = vocabulary("chair")
    seat, leg = vocab.id_of(SEAT), vocab.id_of(LEG)
    segmentation = np.where(mask[::2, ::2], seat, 0).astype(np.uint8)
    band = np.zeros_like(segmentation, bool)
    band[40:48] = True  # a strip across the body, labelled as the legs
    segmentation[band & mask[::2, ::2]] = leg
    out = with_silhouette_legs(segmentation, mask, "chair", [SEAT, LEG], legs_only=True)
    leg_cells = legs[::2, ::2]
    assert (out[leg_cells] == leg).mean() > 0.85
    assert not (out[~leg_cells] == leg).any()  # nowhere else
    assert (out[~leg_cells & ~band] == segmentation[~leg_cells & ~band]).all()
    kept = with_silhouette_legs(segmentation, mask, "chair", [SEAT, LEG])
    assert (kept[band & ~leg_cells & mask[::2, ::2]] == leg).all()  # without legs_only the band keeps its label
