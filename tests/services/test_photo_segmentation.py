"""The pipeline's segmenter labels a photographed object's parts, and better than the PhotoShape+ U-Net.

Renders of generated shapes the networks never saw (another build seed than the training data's), with
their true label maps, go through the pipeline's own steps: the cut-out framed at 256 px, the material
backbone's maps, the decoder. A user would check that the back, the seat and the legs are found where
they are.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from services.models import load_model
from services.photo import Photo, prepare_photo
from services.photo_segmentation import (
    nearest_shape_label,
    segment_maps,
    segment_photo,
    segmentation_model_name,
)
from services.predict import backbone_maps
from tmt.data.assign import material_group
from tmt.labels import vocabulary
from tmt.vision.crop import crop_resize, resize_mask

SIZE = 128  # the translation's size, where the pipeline's regions live


@pytest.fixture(scope="module")
def chair_views(tmp_path_factory, library):
    """(framed RGB, framed mask at SIZE, true labels at SIZE) for 8 rendered chair views."""
    from tmt.data.build import BuildConfig, build_dataset

    out = tmp_path_factory.mktemp("segmented")
    build_dataset(BuildConfig("chair", shapes=4, views=2, seed=911, size=256), out, library=library)
    views = []
    for color in sorted(out.glob("*/*_color.png")):
        stem = color.name[:2]
        image = cv2.imread(str(color), cv2.IMREAD_UNCHANGED)
        labels = cv2.imread(str(color.with_name(f"{stem}_label.png")), cv2.IMREAD_UNCHANGED)
        mask = labels > 0
        if image.shape[2] == 4:  # a cut-out render
            rgba = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
            photo = Photo(rgba[..., :3].copy(), rgba[..., 3].copy(), "render")
        else:  # a render over a background: the true mask cuts it out
            photo = Photo(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), None, "render")
        prepared = prepare_photo(photo, mask, 256)
        small_mask = resize_mask(prepared.mask, SIZE)
        truth = np.where(small_mask, crop_resize(labels, prepared.box, SIZE, nearest=True), 0)
        views.append((prepared.rgb, small_mask, truth))
    return views


def _accuracy(predicted: np.ndarray, truth: np.ndarray, group: bool = False) -> float:
    on = (truth > 0) & (predicted > 0)
    if group:
        vocab = vocabulary("chair")
        top = np.vectorize(lambda v: material_group("chair", vocab.path_of(int(v))) if v else "", otypes=[object])
        return float((top(predicted[on]) == top(truth[on])).mean())
    return float((predicted[on] == truth[on]).mean())


def test_the_segmenter_finds_the_parts_of_a_chair_it_never_saw(chair_views):
    backbone = load_model("material_backbone", threads=1)
    segmenter = load_model(segmentation_model_name("chair"), threads=1)
    unet = load_model("segmentation_chair", threads=1)
    ours, theirs, groups = [], [], []
    for rgb, mask, truth in chair_views:
        labels = segment_maps(segmenter, backbone_maps(backbone, rgb), mask)
        assert labels.shape == truth.shape and not labels[~mask].any() and labels[mask].all()
        ours.append(_accuracy(labels, truth))
        groups.append(_accuracy(labels, truth, group=True))
        theirs.append(_accuracy(segment_photo(unet, rgb, mask, SIZE), truth))
    print(f"pixel accuracy: ours {np.mean(ours):.3f} (min {min(ours):.3f}), U-Net {np.mean(theirs):.3f}; "
          f"material group right {np.mean(groups):.3f}")
    assert np.mean(ours) >= 0.85 and min(ours) >= 0.6  # measured 0.917, min 0.710
    assert np.mean(groups) >= 0.93  # back, seat, arms, base: 0.976
    assert np.mean(ours) >= np.mean(theirs) + 0.03  # the U-Net: 0.849


def test_a_segment_stands_for_the_shape_label_it_shares_most_with():
    shape = [
        "chair/chair_back/back_frame/back_frame_vertical_bar",
        "chair/chair_seat/seat_surface",
        "chair/chair_base/regular_leg_base/leg",
        "chair/chair_base/regular_leg_base/runner",
    ]
    assert nearest_shape_label("chair/chair_seat/seat_surface", shape) == "chair/chair_seat/seat_surface"
    # A finer label of the same kind: the shape's.
    assert nearest_shape_label("chair/chair_seat/seat_surface/seat_single_surface", shape) == shape[1]
    # A padded back on a shape whose only back label is a frame bar: the group alone says too little.
    assert nearest_shape_label("chair/chair_back/back_surface/back_single_surface", shape) is None
    # Legs or runners? Two labels share as much: the segment says nothing for certain.
    assert nearest_shape_label("chair/chair_base/regular_leg_base/bar_stretcher", shape) is None
    # Arms the shape has not: no label of its group.
    assert nearest_shape_label("chair/chair_arm/arm_sofa_style", shape) is None
