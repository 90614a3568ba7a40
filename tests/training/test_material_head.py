"""The material network on the pretrained backbone: region descriptors, photo degradation, the head's
Settings, the colour rule, the floors and the export that the service loads."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from services.material_rule import material_scores
from services.models import load_model
from services.predict import predict_regions
from tmt.data.assign import MATERIAL_GROUPS
from tmt.data.build import BuildConfig, build_dataset
from tmt.vision.regions import colour_stats, part_context, pool_under_masks, region_colours, to_lab
from training.material.features import FeatureConfig
from training.material.fit import colour_floor, fit_material, library_arrays
from training.material.head import FeatureSet, load_head
from training.material.head_export import export_head
from training.material.photo_aug import photo_degrade
from training.material.translated_pairs import (
    PIECE,
    PairRegionSet,
    PairSetConfig,
    PairTuneConfig,
    finetune_on_pairs,
)


def test_pooling_is_the_mask_weighted_mean_and_keeps_thin_parts():
    fmap = np.zeros((2, 4, 4), np.float32)
    fmap[0, :, :2], fmap[0, :, 2:] = 1.0, 3.0  # channel 0: left half 1, right half 3
    fmap[1] = 5.0
    masks = np.zeros((3, 16, 16), bool)
    masks[0, :, :8] = True  # the left half
    masks[1] = True  # everything
    masks[2, 5, 13] = True  # one pixel, a quarter of a map cell
    pooled = pool_under_masks([fmap], masks)
    np.testing.assert_allclose(pooled[0], [1.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(pooled[1], [2.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(pooled[2], [3.0, 5.0], atol=1e-6)


def test_spread_pooling_tells_an_even_region_from_a_patterned_one_of_the_same_mean():
    from tmt.vision.regions import DescriptorLayout

    fmap = np.full((2, 4, 4), 2.0, np.float32)  # channel 0 even
    fmap[1, ::2], fmap[1, 1::2] = 0.0, 4.0  # channel 1 striped: the same mean, spread 2
    masks = np.zeros((2, 16, 16), bool)
    masks[0] = True  # everything
    masks[1, :4] = True  # one stripe only: no spread
    pooled = pool_under_masks([fmap], masks, spread=True)
    np.testing.assert_allclose(pooled[0], [2.0, 2.0, 0.0, 2.0], atol=1e-5)  # means, then spreads
    np.testing.assert_allclose(pooled[1], [2.0, 0.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(pool_under_masks([fmap], masks), pooled[:, :2])  # the means alone without it
    layout = DescriptorLayout.of("lite0", spread=True)
    assert layout.pooled == 2 * DescriptorLayout.of("lite0").pooled  # the context follows both blocks
    assert layout.context.start == layout.pooled


def test_colour_stats_are_the_regions_lab():
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[:, :4] = (200, 30, 30)
    rgb[:, 4:] = (20, 20, 200)
    masks = np.zeros((2, 8, 8), bool)
    masks[0, :, :4] = True
    masks[1, :, 2:6] = True  # half red, half blue
    stats = colour_stats(rgb, masks)
    red = to_lab(np.array([[[200, 30, 30]]], np.uint8))[0, 0]
    np.testing.assert_allclose(stats[0, :3], red, atol=1e-3)
    np.testing.assert_allclose(stats[0, 3:], 0.0, atol=1e-3)
    assert stats[1, 3:].max() > 10  # a mixed region has spread


def test_a_thin_legs_colour_is_its_own_pixels_not_the_white_around_it():
    """A leg 3 px wide in the 256 px framed photo is a 1-2 px region at 128 px: averaged down, its colour
    would be half the white background; upsampled and kept to the object mask it is the leg's."""
    rgb = np.full((256, 256, 3), 255, np.uint8)
    rgb[40:220, 101:104] = (30, 30, 35)  # a dark metal leg over white
    object_mask = np.zeros((256, 256), bool)
    object_mask[40:220, 101:104] = True
    region = np.zeros((1, 128, 128), bool)
    region[0, 20:110, 50:52] = True  # the leg at the regions' size, a little wider than the leg
    dark = to_lab(np.array([[[30, 30, 35]]], np.uint8))[0, 0]
    own = region_colours(rgb, region, object_mask)
    np.testing.assert_allclose(own[0, :3], dark, atol=1e-3)
    small = cv2.resize(rgb, (128, 128), interpolation=cv2.INTER_AREA)
    assert colour_stats(small, region)[0, 0] > dark[0] + 20  # what averaging down gave: much lighter
    # A region with no object pixel under it keeps its own pixels rather than none.
    off = np.zeros((1, 128, 128), bool)
    off[0, 0:4, 0:4] = True
    np.testing.assert_allclose(region_colours(rgb, off, object_mask)[0, :3], to_lab(rgb[:1, :1])[0, 0], atol=1e-3)


def test_part_context_is_the_labels_material_group():
    labels = ["chair/chair_seat/seat_surface/seat_single_surface", "chair/chair_base/regular_leg_base/leg", None]
    context = part_context("chair", labels)
    assert context.shape == (3, len(MATERIAL_GROUPS))
    assert MATERIAL_GROUPS[context[0].argmax()] == "chair/upholstery"
    assert MATERIAL_GROUPS[context[1].argmax()] == "chair/frame"
    assert context[0].sum() == context[1].sum() == 1.0 and context[2].sum() == 0.0  # unknown: no group


def test_context_swap_moves_a_share_of_groups_to_what_the_same_place_can_be():
    import torch

    from tmt.vision.regions import POOLED_CHANNELS
    from training.material.head import swap_context

    back = "chair/chair_back/back_surface/back_surface_vertical_bar"  # slats
    labels = [back] * 600 + ["bed/bed_sleep_area/mattress"] * 200 + [None] * 200
    category = ["chair"] * 600 + ["bed"] * 400
    context = torch.from_numpy(np.concatenate([part_context(c, [lab]) for c, lab in zip(category, labels)]))
    x = torch.cat([torch.rand(len(labels), POOLED_CHANNELS), context, torch.rand(len(labels), 6)], dim=1)
    swapped = swap_context(x, 0.25, np.random.default_rng(0))
    groups = swapped[:, POOLED_CHANNELS : POOLED_CHANNELS + len(MATERIAL_GROUPS)]
    now = [MATERIAL_GROUPS[int(g)] for g in groups[:600].argmax(1)]
    moved = np.mean([g != "chair/slats" for g in now])
    assert 0.2 < moved < 0.3  # about the share asked for
    assert set(now) == {"chair/slats", "chair/upholstery", "chair/frame"}  # a back's bars may be a padded back
    assert torch.equal(groups[600:800], context[600:800])  # a mattress stays a mattress
    assert torch.equal(groups.sum(1)[:800], torch.ones(800)) and groups[800:].sum() == 0  # one-hot; none stays none
    assert torch.equal(swapped[:, :POOLED_CHANNELS], x[:, :POOLED_CHANNELS]) and torch.equal(swapped[:, -6:], x[:, -6:])
    assert torch.equal(x[:, POOLED_CHANNELS : POOLED_CHANNELS + len(MATERIAL_GROUPS)], context)  # the input is not changed


def test_photo_degradation_is_seeded_and_off_at_zero():
    rgb = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    assert photo_degrade(rgb, np.random.default_rng(1), 0.0)[0] is rgb
    a, applied = photo_degrade(rgb, np.random.default_rng(1))
    b, _ = photo_degrade(rgb, np.random.default_rng(1))
    assert np.array_equal(a, b) and a.shape == rgb.shape and a.dtype == np.uint8
    assert not np.array_equal(a, rgb) and {"warmth", "exposure"} <= applied.keys()


def test_small_photo_share_and_scale_are_what_training_asks_for():
    rgb = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    draws = [photo_degrade(rgb, np.random.default_rng(seed), 1.0, (0.5, 0.2))[1] for seed in range(400)]
    scales = [d["downscale"] for d in draws if "downscale" in d]
    assert 0.42 < len(scales) / len(draws) < 0.58  # about half the images are small photos
    assert min(scales) >= 0.2 and max(scales) <= 0.8 and min(scales) < 0.3  # down to the smallest scale asked
    default = [photo_degrade(rgb, np.random.default_rng(seed))[1] for seed in range(400)]
    assert all(d.get("downscale", 1.0) >= 0.35 for d in default) and 0.22 < sum("downscale" in d for d in default) / 400 < 0.38


def test_coloured_lights_tint_the_two_sides_differently_and_are_off_by_default():
    grey = np.full((64, 64, 3), 128, np.uint8)
    plain = photo_degrade(grey, np.random.default_rng(3))
    assert np.array_equal(plain[0], photo_degrade(grey, np.random.default_rng(3), coloured_lights=0.0)[0])
    lit, applied = [], []
    for seed in range(40):
        out, done = photo_degrade(grey, np.random.default_rng(seed), 1.0, coloured_lights=1.0)
        lit.append(out.astype(np.float32))
        applied.append(done.get("coloured_lights", False))
    assert all(applied)
    chroma = lambda rgb: rgb.max(-1) - rgb.min(-1)  # grey has none; a coloured light gives it some
    assert np.median([chroma(x).mean() for x in lit]) > 8
    corners = [np.abs(x[2, 2] - x[-3, -3]).max() for x in lit]  # the two lights meet across the picture
    assert np.median(corners) > 8


def test_colour_rule_prefers_the_material_of_the_regions_colour():
    material_category = np.array([0, 0, 1])
    material_lab = np.array([[30.0, 20.0, 20.0], [70.0, 0.0, 0.0], [50.0, 0.0, 0.0]])
    cat = np.array([[4.0, 0.0, 0.0, 0.0, 0.0]])  # sure of category 0
    mat = np.array([[1.0, 0.0, 0.0]])  # the material head leans to material 0
    region = np.array([[69.0, 1.0, 0.0]])  # but the region looks like material 1
    assert material_scores(cat, mat, material_category).argmax() == 0
    ruled = material_scores(cat, mat, material_category, region, material_lab, sigma=8.0)
    assert ruled.argmax() == 1 and ruled.sum() == pytest.approx(1.0)
    # Colour does not override a confident category: material 2 is closer in colour to nothing here.
    assert ruled[0, 2] < ruled[0, 1]


@pytest.fixture(scope="module")
def run(tmp_path_factory, library):
    data = tmp_path_factory.mktemp("mat-head-data")
    build_dataset(BuildConfig("chair", shapes=10, views=2, seed=3, size=128, test_every=5), data, library=library)
    out = tmp_path_factory.mktemp("mat-head-run")
    metrics = fit_material([data], out, steps=40, feature_config=FeatureConfig(copies=1, keep_maps=True), workers=1, log=lambda *_: None)
    return data, out, metrics


def test_fit_writes_descriptors_settings_and_floors(run, library):
    data, out, metrics = run
    train = FeatureSet.load(out / "features_train.npz")
    assert train.x.shape[1] == 24 + 40 + 112 + 320 + len(MATERIAL_GROUPS) + 6 and len(train) > 20
    context = train.x[:, 496:-6]  # every training region knows its part's group, and it is a chair's
    assert np.array_equal(context.sum(1), np.ones(len(train)))
    assert {MATERIAL_GROUPS[i] for i in context.argmax(1)} <= {g for g in MATERIAL_GROUPS if g.startswith("chair/")}
    # Every descriptor's material is the one the build assigned to that label.
    assigned = {
        int(p["material_id"]) for d in data.iterdir() if d.is_dir() for p in json.loads((d / "assignment.json").read_text()).values()
    }
    assert set(train.material.tolist()) <= assigned
    assert {0, 1} == set(np.unique(train.kind).tolist())  # whole parts and superpixel pieces
    assert set(metrics["settings"]) == {"1", "2", "3"}
    for setting in metrics["settings"].values():
        for rule in ("without_colour_rule", "with_colour_rule"):
            assert 0 <= setting[rule]["cat_acc"] <= 100 and setting[rule]["regions"] == metrics["regions"]["test"]
    assert set(metrics["floors"]) == {"colour_nearest_neighbour", "most_common_category"}
    ablation = metrics["ablations"]["setting3_without_part_context"]["with_colour_rule"]
    assert ablation["regions"] == metrics["regions"]["test"]
    # The colour floor really is a nearest neighbour: a training region finds itself.
    assert (colour_floor(train, train.subset(np.arange(10))) == train.material[:10]).mean() >= 0.9


def test_export_gives_the_service_a_working_predictor(run, tmp_path):
    _, out, metrics = run
    sidecar = export_head(out / "setting3" / "model.pt", tmp_path / "material.onnx", run_dir=out, metrics=metrics)
    assert sidecar["parity"]["outputs"]["material_logits"]["max_abs"] < 1e-4
    assert (tmp_path / "material_backbone.onnx").exists() and (tmp_path / sidecar["floors"]["colour_table"]).exists()
    model = load_model("material", tmp_path, threads=1)
    rgb = np.full((256, 256, 3), 255, np.uint8)
    cv2.rectangle(rgb, (60, 60), (200, 200), (150, 90, 40), -1)
    masks = [np.zeros((128, 128), bool), np.zeros((128, 128), bool)]
    masks[0][30:100, 30:100] = True
    masks[1][90:100, 30:40] = True  # a small piece
    assert sidecar["context"]["groups"] == list(MATERIAL_GROUPS)
    probs = predict_regions(model, rgb, None, masks)
    assert probs.shape == (2, 600) and np.allclose(probs.sum(1), 1.0, atol=1e-4)
    # The part labels reach the head: a seat and a leg with the same pixels are predicted differently.
    labels = ["chair/chair_seat/seat_surface/seat_single_surface", "chair/chair_base/regular_leg_base/leg"]
    seat = predict_regions(model, rgb, None, [masks[0], masks[0]], category="chair", labels=labels)
    assert not np.allclose(seat[0], seat[1])
    # With the colour rule the choice is closer in colour to the region than without it.
    plain = predict_regions(model, rgb, None, masks, colour_rule=False)
    lab = np.asarray(sidecar["materials"]["lab"])
    region = to_lab(np.array([[[150, 90, 40]]], np.uint8))[0, 0]
    if sidecar["colour_rule"]["sigma"]:
        assert np.linalg.norm(lab[probs[0].argmax()] - region) <= np.linalg.norm(lab[plain[0].argmax()] - region)


@pytest.mark.parametrize("variant", ["lite0", "lite2"])
def test_each_backbone_variant_gives_the_maps_its_descriptor_layout_expects(variant):
    from tmt.vision.regions import BACKBONE_CHANNELS, DescriptorLayout
    from training.material.backbone import FeaturePyramid

    pyramid = FeaturePyramid(variant=variant)
    assert tuple(pyramid.channels()) == BACKBONE_CHANNELS[variant]
    with torch.no_grad():
        maps = pyramid(torch.zeros(1, 3, 224, 224))
    assert [m.shape[-1] for m in maps] == [56, 28, 14, 7]  # strides 4, 8, 16, 32
    layout = DescriptorLayout.of(variant)
    assert layout.context.start == sum(BACKBONE_CHANNELS[variant]) and layout.texture.stop == sum(BACKBONE_CHANNELS[variant][:2])


def test_a_head_on_the_wider_backbone_ships_and_reads_its_own_backbone(library, tmp_path):
    """Descriptors read with EfficientNet-Lite2: the part-group swap finds their context, and the exported head
    brings its backbone as models/material_backbone_lite2, which the service runs for it beside the shared one."""
    from services.predict import backbone_for

    data = tmp_path / "data"
    build_dataset(BuildConfig("chair", shapes=5, views=2, seed=4, size=256, test_every=5), data, library=library)
    metrics = fit_material([data], tmp_path / "run", settings=(3,), steps=20, workers=1, log=lambda *_: None,
                           feature_config=FeatureConfig(copies=1, backbone="lite2"), context_noise=0.5)
    assert metrics["settings"]["3"]
    train = FeatureSet.load(tmp_path / "run" / "features_train.npz")
    assert train.layout.pooled == 24 + 48 + 120 + 352 and train.x.shape[1] == 544 + len(MATERIAL_GROUPS) + 6
    assert train.layout.carries_context(train.x.shape[1])
    context = train.x[:, train.layout.context]
    assert np.allclose(context.sum(1), 1.0)  # the one-hot sits where the layout says
    sidecar = export_head(tmp_path / "run" / "setting3" / "model.pt", tmp_path / "models" / "material.onnx",
                          run_dir=tmp_path / "run")
    assert sidecar["backbone"] == "material_backbone_lite2"
    assert not (tmp_path / "models" / "material_backbone.onnx").exists()  # the shared backbone is not replaced
    backbone_sidecar = json.loads((tmp_path / "models" / "material_backbone_lite2.json").read_text())
    assert (backbone_sidecar["model"], backbone_sidecar["onnx"], backbone_sidecar["variant"]) == (
        "material_backbone_lite2", "material_backbone_lite2.onnx", "lite2")
    for name in backbone_sidecar["golden"]["input"], backbone_sidecar["golden"]["output"]:
        assert (tmp_path / "models" / name).is_file()
    model = load_model("material", tmp_path / "models", threads=1)
    backbone = backbone_for(model)
    assert backbone.path.name == "material_backbone_lite2.onnx"
    golden = np.load(tmp_path / "models" / backbone_sidecar["golden"]["input"])
    maps = backbone.run(image=golden)
    assert [m.shape[1] for m in maps.values()] == [24, 48, 120, 352]
    rgb = np.full((256, 256, 3), 255, np.uint8)
    cv2.rectangle(rgb, (60, 60), (200, 200), (150, 90, 40), -1)
    mask = np.zeros((128, 128), bool)
    mask[30:100, 30:100] = True
    probs = predict_regions(model, rgb, None, [mask], category="chair", labels=["chair/chair_seat/seat_surface/seat_single_surface"])
    assert probs.shape == (1, 600) and np.allclose(probs.sum(1), 1.0, atol=1e-4)


def test_fine_tuning_refuses_descriptors_of_another_backbone(tmp_path):
    from training.material.finetune import MapSet

    meta = json.dumps({"config": {"backbone": "lite2"}})
    path = tmp_path / "features_train.npz"
    np.savez(path, x=np.zeros((2, 8), np.float32), material=np.zeros(2, np.int64), category=np.zeros(2, np.int64),
             shape=np.zeros(2, np.int32), kind=np.zeros(2, np.int8), image=np.zeros(2, np.int32),
             weights=np.zeros((2, 49), np.float32), maps=np.zeros((1, 112, 14, 14), np.float16), meta=meta)
    with pytest.raises(ValueError, match="lite2"):
        MapSet.load(path)


def test_a_head_trained_at_a_finer_frame_reads_the_photo_there(library, tmp_path):
    """Renders at 256 px framed at 512 and read at 448: the head's sidecar says so, and the service frames the
    user's photo at 512 from its own pixels (not the 256 px working frame scaled up) for that head."""
    from services.photo import Photo, prepare_photo

    data = tmp_path / "data"
    build_dataset(BuildConfig("chair", shapes=5, views=2, seed=4, size=256, test_every=5), data, library=library)
    config = FeatureConfig(copies=1, frame=512, backbone_size=448)
    metrics = fit_material([data], tmp_path / "run", settings=(3,), steps=20, feature_config=config, workers=1,
                           log=lambda *_: None)
    assert metrics["frame"] == 512 and metrics["backbone_size"] == 448
    backbone = json.loads((tmp_path / "run" / "material_backbone.json").read_text())
    assert backbone["parity"]["at_2x"]["outputs"]["features_s4"]["max_abs"] < 1e-3  # one file, any size
    sidecar = export_head(tmp_path / "run" / "setting3" / "model.pt", tmp_path / "models" / "material.onnx",
                          run_dir=tmp_path / "run")
    assert (sidecar["frame"], sidecar["input_size"]) == (512, 448)
    model = load_model("material", tmp_path / "models", threads=1)
    rng = np.random.default_rng(0)
    photo_rgb = np.full((900, 900, 3), 255, np.uint8)
    photo_rgb[200:700, 250:650] = rng.integers(0, 255, (500, 400, 3), dtype=np.uint8)  # fine texture
    mask = np.zeros((900, 900), bool)
    mask[200:700, 250:650] = True
    prepared = prepare_photo(Photo(photo_rgb, None, "test"), mask, 256)
    fine_rgb, fine_mask = prepared.framed(512)
    assert fine_rgb.shape == (512, 512, 3) and fine_mask.shape == (512, 512) and prepared.framed(256)[0] is prepared.rgb
    # The same square: the fine frame scaled down is the working frame.
    assert np.abs(cv2.resize(fine_rgb, (256, 256), interpolation=cv2.INTER_AREA).astype(int) - prepared.rgb).mean() < 12
    region = [cv2.resize(prepared.mask.astype(np.uint8), (128, 128), interpolation=cv2.INTER_NEAREST) > 0]
    read = predict_regions(model, prepared.rgb, prepared.mask, region, photo=prepared)
    direct = predict_regions(model, fine_rgb, fine_mask, region)
    scaled_up = predict_regions(model, prepared.rgb, prepared.mask, region)
    assert np.allclose(read, direct, atol=1e-6)
    assert not np.allclose(read, scaled_up, atol=1e-4)


def test_a_views_detail_is_its_box_in_the_pixels_the_small_photo_shrink_left():
    from tmt.vision.regions import photo_detail
    from training.material.features import photo_like_view

    rgb = np.full((512, 512, 3), 255, np.uint8)
    rgb[100:400, 150:350] = (120, 80, 60)
    mask = np.zeros((512, 512), bool)
    mask[100:400, 150:350] = True
    sharp, sharp_detail = photo_like_view(rgb, None, mask, np.random.default_rng(2), 1.0, 0.0, 512, (0.0, 0.35))
    assert sharp_detail == pytest.approx(photo_detail(sharp.box.side, 512)) and -1 < sharp_detail < 0
    # Always shrunk: the same draws as photo_degrade's, so its factor is known.
    _, applied = photo_degrade(rgb, np.random.default_rng(2), 1.0, (1.0, 0.35))
    small, small_detail = photo_like_view(rgb, None, mask, np.random.default_rng(2), 1.0, 0.0, 512, (1.0, 0.35))
    assert small_detail == pytest.approx(np.log2(small.box.side * applied["downscale"] / 512), abs=1e-6)
    assert small_detail < sharp_detail
    assert photo_detail(100, 512) == pytest.approx(np.log2(100 / 512)) and photo_detail(2000, 512) == 0.0
    assert photo_detail(10, 512) == -3.0  # clipped to the range the training views span


def test_a_head_told_the_photos_detail_reads_it_from_the_photos_own_pixels(library, tmp_path):
    """Descriptors with the view's detail: the sidecar says so, and the service gives the head the detail of the
    photo the frame was cut from, so a small photo's frame is read unlike the same pixels from a large one."""
    from services.photo import Photo, prepare_photo

    data = tmp_path / "data"
    build_dataset(BuildConfig("chair", shapes=5, views=2, seed=4, size=256, test_every=5), data, library=library)
    config = FeatureConfig(copies=1, frame=512, backbone_size=448, small_photos=(0.5, 0.25), detail=True)
    metrics = fit_material([data], tmp_path / "run", settings=(3,), steps=20, feature_config=config, workers=1,
                           log=lambda *_: None)
    assert metrics["detail"] is True
    train = FeatureSet.load(tmp_path / "run" / "features_train.npz")
    detail = train.x[:, -7].astype(np.float32)  # just before the 6 colour statistics
    assert train.x.shape[1] == 496 + len(MATERIAL_GROUPS) + 1 + 6
    assert train.layout.carries_context(train.x.shape[1]) and not train.layout.carries_context(496 + 1 + 6)  # the part-group swap still applies
    assert detail.min() >= -3 and detail.max() <= 0 and len(np.unique(detail)) > 2  # views of several sizes
    sidecar = export_head(tmp_path / "run" / "setting3" / "model.pt", tmp_path / "models" / "material.onnx",
                          run_dir=tmp_path / "run")
    assert sidecar["detail"]["function"] == "tmt.vision.regions.photo_detail"
    assert sidecar["input"]["shape"][1] == train.x.shape[1]
    model = load_model("material", tmp_path / "models", threads=1)
    texture = np.random.default_rng(0).integers(0, 255, (100, 80, 3), dtype=np.uint8)

    def photo_of(scale: int):
        rgb = np.full((180 * scale, 180 * scale, 3), 255, np.uint8)
        rgb[40 * scale : 140 * scale, 50 * scale : 130 * scale] = cv2.resize(
            texture, (80 * scale, 100 * scale), interpolation=cv2.INTER_NEAREST
        )
        mask = np.zeros(rgb.shape[:2], bool)
        mask[40 * scale : 140 * scale, 50 * scale : 130 * scale] = True
        return prepare_photo(Photo(rgb, None, "test"), mask, 256)

    region = [np.zeros((128, 128), bool)]
    region[0][20:108, 30:98] = True
    large, small = photo_of(8), photo_of(1)  # the object 800 and 100 px tall
    for prepared, sharp in ((large, True), (small, False)):
        framed_rgb, framed_mask = prepared.framed(512)
        read = predict_regions(model, prepared.rgb, prepared.mask, region, photo=prepared)
        direct = predict_regions(model, framed_rgb, framed_mask, region)  # the 512 px image alone: detail 0
        assert np.allclose(read, direct, atol=1e-6) == sharp


def test_a_head_on_the_maps_spreads_says_so_and_the_service_reads_them(library, tmp_path):
    """Descriptors with each map's spread beside its mean: twice the pooled columns, the part context after
    both (its swap still applies), the sidecar's ``spread``, and the service builds the same descriptors."""
    from services.predict import backbone_for, region_descriptors

    data = tmp_path / "data"
    build_dataset(BuildConfig("chair", shapes=5, views=2, seed=4, size=128, test_every=5), data, library=library)
    metrics = fit_material([data], tmp_path / "run", settings=(3,), steps=20, workers=1, log=lambda *_: None,
                           feature_config=FeatureConfig(copies=1, spread=True), context_noise=0.5)
    assert metrics["settings"]["3"]["with_colour_rule"]["regions"] > 0
    train = FeatureSet.load(tmp_path / "run" / "features_train.npz")
    assert train.layout.pooled == 2 * 496 and train.x.shape[1] == 2 * 496 + len(MATERIAL_GROUPS) + 6
    assert np.array_equal(train.x[:, train.layout.context].sum(1), np.ones(len(train)))  # the context where it is
    assert (train.x[:, 496:992] >= 0).all() and train.x[:, 496:992].max() > 0  # spreads: never negative, not all 0
    sidecar = export_head(tmp_path / "run" / "setting3" / "model.pt", tmp_path / "models" / "material.onnx",
                          run_dir=tmp_path / "run")
    assert "spread" in sidecar and sidecar["input"]["shape"][1] == train.x.shape[1]
    model = load_model("material", tmp_path / "models", threads=1)
    rgb = np.random.default_rng(1).integers(0, 255, (256, 256, 3), dtype=np.uint8)
    masks = [np.zeros((128, 128), bool), np.ones((128, 128), bool)]
    masks[0][10:60, 20:90] = True
    x = region_descriptors(backbone_for(model), rgb, masks, spread=True)
    assert x.shape == (2, 2 * 496 + 6)
    probs = predict_regions(model, rgb, None, masks, category="chair", labels=[None, None])
    assert probs.shape == (2, len(library.specs)) and np.allclose(probs.sum(1), 1.0, atol=1e-4)


def test_texture_dropout_hides_the_shallow_maps_in_training_only():
    from tmt.vision.regions import TEXTURE
    from training.material.head import HeadConfig, MaterialHead

    torch.manual_seed(0)
    head = MaterialHead(HeadConfig(in_dim=30 + TEXTURE.stop, n_materials=7))
    head.texture_dropout = 1.0
    x = torch.randn(4, 30 + TEXTURE.stop)
    other = x.clone()
    other[:, TEXTURE] = torch.randn(4, TEXTURE.stop)  # another texture, the rest the same
    head.trunk[2].p = 0.0  # the trunk's own dropout off: the outputs compare exactly
    head.train()
    assert all(torch.allclose(a, b) for a, b in zip(head(x), head(other)))
    head.eval()  # the exported head reads every column
    assert not torch.allclose(head(x)[0], head(other)[0])


def test_an_ensemble_averages_its_members_and_exports_as_one_graph(run, tmp_path):
    import torch

    from training.material.fit import library_arrays
    from training.material.head import HeadTrainConfig, load_head, train_ensemble

    _, out, _ = run
    train = FeatureSet.load(out / "features_train.npz")
    D, material_category = library_arrays()
    config = HeadTrainConfig(setting=3, steps=30, seed=5, context_noise=0.25)
    ensemble = train_ensemble(train, tmp_path / "setting3", config, D, material_category, members=2)
    first, _ = load_head(tmp_path / "setting3" / "member0" / "model.pt")
    second, second_ckpt = load_head(tmp_path / "setting3" / "member1" / "model.pt")
    assert second_ckpt["train_config"]["seed"] == 6  # successive seeds
    x = torch.from_numpy(train.x[:8])
    with torch.no_grad():
        both = [first(x), second(x)]
        expected = [(a + b) / 2 for a, b in zip(*both)]
        loaded, ckpt = load_head(tmp_path / "setting3" / "model.pt")
        for got in (ensemble(x), loaded(x)):
            assert all(torch.allclose(g, e, atol=1e-6) for g, e in zip(got, expected))
    assert ckpt["train_config"]["members"] == 2 and not torch.allclose(both[0][1], both[1][1])
    (tmp_path / "setting3" / "rule.json").write_text((out / "setting3" / "rule.json").read_text())
    sidecar = export_head(tmp_path / "setting3" / "model.pt", tmp_path / "material.onnx", run_dir=out)
    assert sidecar["parity"]["outputs"]["material_logits"]["max_abs"] < 1e-4
    assert sidecar["training"]["config"]["members"] == 2


def test_finetune_trains_the_top_stage_resumes_and_exports_it(run, tmp_path):
    """The backbone's stride-32 stage fine-tuned with the head, from the maps the descriptors kept."""
    import onnxruntime as ort
    import torch

    from training.material.backbone import export_backbone
    from training.material.finetune import (
        S32,
        FinetuneConfig,
        MapSet,
        TopStage,
        evaluate_finetuned,
        finetune,
        tuned_features,
    )
    from training.material.fit import library_arrays

    _, out, metrics = run
    D, _ = library_arrays()
    kept = MapSet.load(out / "features_train.npz")
    assert kept.maps.shape[1:] == (112, 14, 14) and kept.weights.shape == (len(kept.regions), 49)
    assert np.allclose(kept.weights.sum(1), 1.0, atol=1e-2) and kept.image.max() < len(kept.maps)
    logs: list[dict] = []
    stage, _ = finetune(out, tmp_path, FinetuneConfig(steps=4, images=2, checkpoint_every=2, log_every=1), D, log=logs.append)
    pretrained = TopStage().state_dict()
    assert any(not torch.equal(v, pretrained[k]) for k, v in stage.state_dict().items() if v.is_floating_point())
    # A restarted run goes on from its last checkpoint rather than from the start: its first record is the
    # fifth step done, and it does two steps.
    logs.clear()
    finetune(out, tmp_path, FinetuneConfig(steps=6, images=2, checkpoint_every=2, log_every=1), D, log=logs.append)
    assert [r["step"] for r in logs if "step" in r] == [5, 6]
    tuned = evaluate_finetuned(out, tmp_path, log=lambda *_: None)
    assert tuned["with_colour_rule"]["regions"] == metrics["regions"]["test"]
    # Only the stride-32 columns of a descriptor change.
    test = MapSet.load(out / "features_test.npz")
    changed = np.abs(tuned_features(stage, test).x - test.regions.x).max(0) > 1e-3
    assert changed[S32].any() and not np.delete(changed, np.arange(S32.start, S32.stop)).any()
    # The exported backbone carries the tuned stage: its stride-32 map is the stage run on its stride-16 map.
    export_backbone(tmp_path / "tuned.onnx", top_stage=stage)
    session = ort.InferenceSession(str(tmp_path / "tuned.onnx"), providers=["CPUExecutionProvider"])
    s16, s32 = session.run(["features_s16", "features_s32"], {"image": np.zeros((1, 3, 224, 224), np.float32)})
    with torch.no_grad():
        np.testing.assert_allclose(stage.eval()(torch.from_numpy(s16)).numpy(), s32, atol=1e-3)


def test_predictors_fine_tuned_on_translated_training_pairs(run, tmp_path, library):
    """Paper 4.3 / Table 2: pairs from the training half of the seeds, the regions each predictor reads with their
    truths, the two predictors fine-tuned with and without L_c, exported for the service."""
    _, out, _ = run
    logs = []
    pair_set = PairSetConfig(pairs_per_group=4, seed=5, categories=("chair",))
    config = PairTuneConfig(steps=8, pairs_per_batch=4, lr=1e-3, consistency=20.0, log_every=1)
    tuned = tmp_path / "pairs"
    metrics = finetune_on_pairs(out, tuned, pair_set=pair_set, config=config, data_dir=tmp_path / "data", log=logs.append)
    records = [json.loads((d / "pair.json").read_text()) for d in sorted((tmp_path / "data").iterdir()) if d.is_dir()]
    assert len(records) == metrics["pairs"] == 12
    assert all(r["seed_a"] < 2**31 and r["seed_b"] < 2**31 for r in records)  # never a benchmark shape
    assert not list((tmp_path / "data").glob("*/photo_unseen_light.png"))

    data = PairRegionSet.load(tuned / "pair_regions.npz")
    assert len(data.photo_x) > 12 and len(data.projection_x) >= 12 and len(data.links) > 0
    order = sorted(records, key=lambda r: ["same_family", "different_family", "different_parts"].index(r["group"]))
    for index, record in enumerate(order):  # a photo row's truth is one of its exemplar's materials, a part's its target's
        exemplar = {p["material_id"] for p in record["exemplar"]["parts"]}
        target = {p["material_id"] for p in record["target"]["parts"]}
        assert set(data.photo_material[data.photo_pair == index]) <= exemplar
        assert set(data.projection_material[data.projection_pair == index]) <= target
    assert (data.projection_pair[data.links[:, 0]] == data.photo_pair[data.links[:, 1]]).all()
    assert (data.photo_kind[data.links[:, 1]] == PIECE).all()

    steps = [r for r in logs if isinstance(r, dict) and "l_c" in r]
    assert len(steps) == 2 * config.steps and any(r["l_c"] > 0 for r in steps[: config.steps])
    assert all(r["l_c"] == 0 for r in steps[config.steps :])  # the "no L_c" pair
    for kind in ("exemplar", "projection"):
        rows = metrics["validation"][kind]
        assert set(rows) == {"before", "finetuned", "finetuned_lc"} and rows["before"]["regions"] > 0
        assert 0 <= rows["finetuned_lc"]["cat_acc"] <= 100
    # L_c pulls the two predictors together on the linked rows.
    def disagreement(suffix: str) -> float:
        D, _ = library_arrays()
        p, _ = load_head(tuned / f"exemplar{suffix}" / "model.pt")
        o, _ = load_head(tuned / f"projection{suffix}" / "model.pt")
        with torch.no_grad():
            probs_p = torch.softmax(p(torch.from_numpy(data.photo_x[data.links[:, 1]]))[1], -1).numpy()
            probs_o = torch.softmax(o(torch.from_numpy(data.projection_x[data.links[:, 0]]))[1], -1).numpy()
        return float(((probs_o @ D) * probs_p).sum(1).mean())

    assert disagreement("") < disagreement("_nolc")

    before = (tuned / "exemplar" / "model.pt").stat().st_mtime
    finetune_on_pairs(out, tuned, pair_set=pair_set, config=config, data_dir=tmp_path / "data", log=logs.append)
    assert (tuned / "exemplar" / "model.pt").stat().st_mtime == before  # resumed: nothing retrained

    sidecar = export_head(tuned / "exemplar" / "model.pt", tmp_path / "material_exemplar.onnx", run_dir=out, copy_backbone=False)
    assert sidecar["parity"]["outputs"]["material_logits"]["max_abs"] < 1e-3
    assert sidecar["training"]["config"]["pair_finetune"]["consistency"] == 20.0
    model = load_model("material_exemplar", tmp_path, threads=1)
    mask = np.zeros((128, 128), bool)
    mask[40:90, 30:100] = True
    rgb = np.full((256, 256, 3), 255, np.uint8)
    rgb[80:180, 60:200] = (140, 90, 50)
    probs = predict_regions(model, rgb, None, [mask], category="chair", labels=["chair/chair_seat"])
    assert probs.shape == (1, len(library.specs)) and probs.sum() == pytest.approx(1.0, abs=1e-4)


def test_region_colours_are_the_same_whether_or_not_the_masks_tile_the_image():
    """Regions at a size that divides the image's are counted block by block; other sizes are brought to the
    image's size first. Both are each region's own pixels on the object."""
    rng = np.random.default_rng(3)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (240, 240, 3), dtype=np.uint8), (9, 9), 3)
    object_mask = np.zeros((240, 240), bool)
    object_mask[30:200, 50:210] = True
    coarse = rng.integers(0, 5, (60, 60))
    tiled = np.stack([coarse == i for i in range(5)])  # 60 px: each pixel a 4 x 4 block
    upsampled = np.stack([cv2.resize(m.astype(np.uint8), (240, 240), interpolation=cv2.INTER_NEAREST) > 0 for m in tiled])
    untiled = np.stack([cv2.resize(m.astype(np.uint8), (70, 70), interpolation=cv2.INTER_NEAREST) > 0 for m in tiled])
    expected = []
    for region in (upsampled & object_mask[None]):
        lab = to_lab(rgb)[region]
        expected.append(np.concatenate([lab.mean(0), lab.std(0)]))
    np.testing.assert_allclose(region_colours(rgb, tiled, object_mask), expected, atol=2e-3)
    by_size = region_colours(rgb, untiled, object_mask)
    assert by_size.shape == (5, 6) and np.abs(by_size - np.array(expected)).max() < 5  # 70 px masks are coarser
