"""Photo loading, background separation and framing (services.photo, services.segment)."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image, ImageFile

from services.photo import load_photo, prepare_photo, separate_object
from tmt.errors import InputError
from tmt.render.backgrounds import KINDS, sample_background

BAD = Path(__file__).resolve().parents[1] / "data" / "bad" / "photos"
BAD_CASES = sorted(
    (Path(name).name, case["cli"]["code"])
    for name, case in json.loads((BAD.parent / "manifest.json").read_text())["files"].items()
    if case["role"] == "photo"
)

# Lower bounds on the mean IoU per background, a margin under what was measured: this test's
# 12 views gave studio_white 0.996, studio_colour 0.99, room 0.954, clutter 0.88; 24 views
# (8 chairs, seed 5) gave 0.997, 0.995, 0.965, 0.79.
MIN_MEAN_IOU = {"studio_white": 0.9, "studio_colour": 0.9, "room": 0.85, "clutter": 0.6}
MIN_VIEW_IOU = {"studio_white": 0.85, "studio_colour": 0.85}


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _encode(array: np.ndarray, fmt: str, **options) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, fmt, **options)
    return buffer.getvalue()


def _test_photo(size: int = 96) -> np.ndarray:
    """A dark box on white with a red top-left corner (to check orientation)."""
    image = np.full((size, size + 32, 3), 245, np.uint8)
    image[size // 4 : 3 * size // 4, size // 3 : size] = (70, 50, 30)
    image[:8, :8] = (255, 0, 0)
    return image


def _over(image: np.ndarray, mask: np.ndarray, background: np.ndarray) -> np.ndarray:
    """The view's object over another background (its alpha where a cut-out, else its mask)."""
    weight = image[..., 3:4] / 255.0 if image.shape[2] == 4 else mask[..., None].astype(np.float64)
    return (image[..., :3] * weight + background * (1.0 - weight) + 0.5).astype(np.uint8)


def test_separation_iou_per_background(views):
    rng = np.random.default_rng(11)
    scores: dict[str, list[float]] = {kind: [] for kind in KINDS}
    for image, mask, kind in views:
        if kind in scores:  # the view as rendered, over its own background
            photo = load_photo(_encode(image, "PNG"), name="render.png")
            scores[kind].append(_iou(separate_object(photo), mask))
        for other in KINDS:
            _, background = sample_background(rng, mask.shape[0], other)
            photo = load_photo(_encode(_over(image, mask, background), "PNG"), name="composite.png")
            scores[other].append(_iou(separate_object(photo), mask))
    means = {kind: round(float(np.mean(v)), 3) for kind, v in scores.items()}
    print("mean IoU per background:", means)
    for kind, bound in MIN_MEAN_IOU.items():
        assert means[kind] >= bound, (kind, means)
    for kind, bound in MIN_VIEW_IOU.items():
        assert min(scores[kind]) >= bound, (kind, scores[kind])


def test_separation_survives_jpeg_and_upscaling(views):
    image, mask, _ = next(v for v in views if v[0].shape[2] == 3)
    _, background = sample_background(np.random.default_rng(3), 256, "studio_white")
    big = cv2.resize(_over(image, mask, background), (1024, 1024), interpolation=cv2.INTER_CUBIC)
    photo = load_photo(_encode(big, "JPEG", quality=80), name="big.jpg")
    found = separate_object(photo)
    assert found.shape == (1024, 1024)
    true = cv2.resize(mask.astype(np.uint8), (1024, 1024), interpolation=cv2.INTER_NEAREST).astype(bool)
    assert _iou(found, true) >= 0.9


def test_alpha_cutout_is_used(views):
    image, mask, _ = next(v for v in views if v[0].shape[2] == 3)
    rgba = np.concatenate([image, np.where(mask, 255, 0).astype(np.uint8)[..., None]], axis=2)
    rgba[~mask, :3] = 255  # the object's own colour would separate just as well: make it unseparable
    rgba[~mask, 3] = 0
    photo = load_photo(_encode(rgba, "PNG"), name="cutout.png")
    assert photo.alpha is not None
    assert np.array_equal(separate_object(photo), mask)


def test_opaque_alpha_is_dropped():
    rgba = np.concatenate([_test_photo(), np.full((96, 128, 1), 255, np.uint8)], axis=2)
    assert load_photo(_encode(rgba, "PNG")).alpha is None


@pytest.mark.parametrize(
    "fmt, options",
    [("JPEG", {"quality": 90}), ("PNG", {}), ("WEBP", {"quality": 90}), ("WEBP", {"lossless": True})],
)
def test_formats_load_as_rgb(fmt, options):
    photo = load_photo(_encode(_test_photo(), fmt, **options), name="photo")
    assert photo.rgb.shape == (96, 128, 3) and photo.rgb.dtype == np.uint8
    assert photo.alpha is None
    assert photo.rgb[2, 2, 0] > 200 and photo.rgb[2, 2, 1] < 60  # still red, still top-left


def test_greyscale_palette_and_16_bit():
    grey = _test_photo()[..., 1]
    photo = load_photo(_encode(grey, "PNG"))
    assert photo.rgb.shape == (96, 128, 3) and np.array_equal(photo.rgb[..., 0], grey)

    palette = Image.fromarray(_test_photo()).quantize(16)
    buffer = io.BytesIO()
    palette.save(buffer, "PNG")
    photo = load_photo(buffer.getvalue())
    assert photo.rgb.shape == (96, 128, 3) and photo.rgb[2, 2, 0] > 200

    deep = (grey.astype(np.uint16) * 257).astype(np.uint16)  # 16-bit: 0..65535
    buffer = io.BytesIO()
    Image.fromarray(deep).save(buffer, "PNG")
    photo = load_photo(buffer.getvalue())
    assert np.abs(photo.rgb[..., 0].astype(int) - grey).max() <= 1  # scaled, not clipped at 255


def test_cmyk_jpeg_becomes_rgb():
    buffer = io.BytesIO()
    Image.fromarray(_test_photo()).convert("CMYK").save(buffer, "JPEG", quality=95)
    photo = load_photo(buffer.getvalue())
    assert photo.rgb.shape == (96, 128, 3)
    assert photo.rgb[2, 2, 0] > 200 and photo.rgb[2, 2, 2] < 80


def test_exif_orientation_is_applied():
    image = Image.fromarray(_test_photo())  # 128 wide, 96 high, red top-left
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 clockwise to display"
    buffer = io.BytesIO()
    image.save(buffer, "JPEG", quality=95, exif=exif.tobytes())
    photo = load_photo(buffer.getvalue())
    assert photo.rgb.shape == (128, 96, 3)  # upright: taller than wide
    assert photo.rgb[2, -3, 0] > 200 and photo.rgb[2, -3, 1] < 60  # the red corner is now top-right


@pytest.mark.parametrize("fmt", ["WEBP", "PNG"])
def test_animation_gives_first_frame(fmt):
    frames = [
        Image.fromarray(np.full((64, 64, 3), colour, np.uint8)) for colour in ((200, 0, 0), (0, 0, 200))
    ]
    buffer = io.BytesIO()
    frames[0].save(buffer, fmt, save_all=True, append_images=frames[1:], duration=100, loop=0, lossless=True)
    photo = load_photo(buffer.getvalue())
    assert photo.rgb.shape == (64, 64, 3)
    assert photo.rgb[32, 32, 0] > 150 and photo.rgb[32, 32, 2] < 50


@pytest.mark.parametrize("name, code", BAD_CASES)
def test_bad_photo_is_refused(name, code):
    path = BAD / name
    assert path.stat().st_size < 50_000
    with pytest.raises(InputError) as caught:
        separate_object(load_photo(path))
    assert caught.value.code == code
    assert caught.value.source == str(path)
    assert name in caught.value.message  # the message names the file


def test_bad_corpus_is_large_enough():
    assert len(BAD_CASES) >= 15
    assert len({code for _, code in BAD_CASES}) >= 6


def test_bomb_is_refused_without_decoding():
    for name in ("bomb.png", "bomb_64mp.png", "bomb.jpg", "bomb.webp"):
        started = time.perf_counter()
        with pytest.raises(InputError) as caught:
            load_photo(BAD / name)
        assert caught.value.code == "photo_too_many_pixels"
        assert time.perf_counter() - started < 1.0, name  # a decode of 10^10 pixels could never be this fast
    assert ImageFile.LOAD_TRUNCATED_IMAGES is False


def test_limits_and_missing_files(tmp_path):
    data = _encode(_test_photo(), "PNG")
    with pytest.raises(InputError) as caught:
        load_photo(data, name="upload", max_bytes=len(data) - 1)
    assert caught.value.code == "photo_too_large_file" and caught.value.source == "upload"
    path = tmp_path / "big.png"
    path.write_bytes(data)
    with pytest.raises(InputError) as caught:
        load_photo(path, max_bytes=100)
    assert caught.value.code == "photo_too_large_file"
    with pytest.raises(InputError) as caught:
        load_photo(data, max_pixels=96 * 128 - 1)
    assert caught.value.code == "photo_too_many_pixels"
    with pytest.raises(InputError) as caught:
        load_photo(tmp_path / "missing.jpg")
    assert caught.value.code == "photo_unreadable" and "missing.jpg" in caught.value.message
    with pytest.raises(InputError) as caught:
        load_photo(tmp_path)
    assert caught.value.code == "photo_unreadable"


def test_prepare_photo_is_object_centred(views):
    image, mask, _ = next(v for v in views if v[0].shape[2] == 3)
    _, background = sample_background(np.random.default_rng(5), 256, "studio_colour")
    # Off-centre in a wide frame: the crop must still centre and fill.
    wide = np.concatenate([np.repeat(background[:, :1], 160, axis=1), _over(image, mask, background)], axis=1)
    photo = load_photo(_encode(wide, "PNG"), name="wide.png")
    found = separate_object(photo)
    prepared = prepare_photo(photo, found, 224)
    assert prepared.rgb.shape == (224, 224, 3) and prepared.rgb.dtype == np.uint8
    assert prepared.mask.shape == (224, 224) and prepared.mask.dtype == bool
    assert prepared.full_mask.shape == wide.shape[:2]
    ys, xs = np.nonzero(prepared.mask)
    centre = np.array([(xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2])
    assert np.abs(centre - 112).max() <= 3
    extent = max(xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min())
    assert abs(extent - 224 * (1 - 2 * 0.08)) <= 4  # fills the frame up to the margin
    # Cut out over white (resampling blends a pixel or two at the edge).
    away = cv2.erode((~prepared.mask).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert (prepared.rgb[away] == 255).all()
    assert prepared.rgb[prepared.mask].mean() < 250


def test_prepare_photo_keeps_soft_alpha_edge():
    rgba = np.zeros((64, 64, 4), np.uint8)
    rgba[16:48, 16:48] = (20, 40, 60, 255)
    rgba[16:48, 15] = (20, 40, 60, 100)  # a half-transparent edge column
    photo = load_photo(_encode(rgba, "PNG"))
    mask = separate_object(photo)
    assert not mask[:, 15].any()  # alpha 100 is outside the mask...
    side = prepare_photo(photo, mask, 64).box.side
    prepared = prepare_photo(photo, mask, side)  # at the box's own size: no resampling
    edge = prepared.rgb[32 - prepared.box.y0, 15 - prepared.box.x0]
    expected = 20 * 100 / 255 + 255 * (1 - 100 / 255)
    assert abs(int(edge[0]) - expected) <= 2  # ...but its soft edge is kept in the cut-out
    assert (prepared.rgb[prepared.mask] == (20, 40, 60)).all()


def test_an_object_that_fills_the_frame_is_still_separated(views):
    """A tight crop over a busy room: the border is the object, not the background, so the
    framed-object fallback separates it instead of refusing the photo."""
    rng = np.random.default_rng(7)
    scores, refused = [], []
    for image, mask, _ in views[:6]:
        _, background = sample_background(rng, mask.shape[0], "clutter")
        ys, xs = np.nonzero(mask)
        y0, y1, x0, x1 = ys.min() + 3, ys.max() - 3, xs.min() + 3, xs.max() - 3  # the object crosses every edge
        crop = _over(image, mask, background)[y0:y1, x0:x1]
        photo = load_photo(_encode(crop, "PNG"), name="tight.png")
        try:
            scores.append(_iou(separate_object(photo), mask[y0:y1, x0:x1]))
        except InputError as err:
            # The fallback does not take a mask that is nearly the whole frame (CENTRED_MAX_SHARE), so a
            # box-like armchair filling ~90 % of its crop is refused, with the clear error.
            assert err.code == "photo_no_object" and "plain background" in err.message
            refused.append(float(mask[y0:y1, x0:x1].mean()))
    print("tight-crop IoU:", [round(s, 3) for s in scores], "refused, object share:", [round(r, 3) for r in refused])
    # Measured: mean 0.58 over five (0.30-0.95); the sixth, an armchair filling 0.90 of its crop, refused.
    # Before the fallback every such crop was refused.
    assert len(scores) >= 5 and all(share >= 0.85 for share in refused), (scores, refused)
    assert float(np.mean(scores)) >= 0.45 and min(scores) > 0.05, scores


def test_a_real_photo_of_a_sofa_in_a_room_is_separated():
    photo = load_photo(Path(__file__).parents[1] / "data" / "real" / "photos" / "coco081061_sofa.jpg")
    share = float(separate_object(photo).mean())
    assert 0.3 <= share <= 0.9, share
