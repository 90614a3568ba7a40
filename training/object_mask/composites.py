"""Training pictures for the object mask: our renders cut out and set into photo-like scenes.

Real photos show furniture in rooms: a wooden floor, a patterned rug, a window, framed pictures,
other furniture beside and in front, the object's own shadow. The renders' own backgrounds are
plain, so the classic colour separation does well on them and fails on rooms. Each picture here is
one render's object (its true mask is the answer) over a scene drawn from the material library's
textures, with other renders as distractors behind, simple occluders in front and, in one mix, props
standing on it (``props``), then the camera degradations the material network trains with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from tmt.render.backgrounds import sample_background
from training.material.photo_aug import photo_degrade
from training.object_mask.props import add_props
from training.object_mask.textures import Textures, tile

SCENE_WEIGHTS = {"studio": 0.25, "room": 0.55, "clutter": 0.2}
RECOLOUR_SHARE = 0.3  # objects drawn in another colour (_recolour)
MAX_SIDE = 256  # composites are drawn at this longest side, then letterboxed like a photo


@dataclass(frozen=True)
class CompositeMix:
    """How often each harder case is drawn."""

    props: float = 0.0  # objects with vases, books, screens or people on them (props.add_props)
    frame_fill: float = 0.2  # objects that fill or overflow the frame (crops, close-ups) ...
    frame_fill_max: float = 1.15  # ... up to this share of the picture
    frame_cut: float = 0.15  # objects cut by the frame's side


# "rooms" trains the shipped mask; "rooms_props" was session 29's trial (docs/ablations.md).
MIXES = {
    "rooms": CompositeMix(),
    "rooms_props": CompositeMix(props=0.35, frame_fill=0.3, frame_fill_max=1.3, frame_cut=0.25),
}


@dataclass
class Cutout:
    rgb: np.ndarray  # (h, w, 3) uint8, cropped to the object's box
    alpha: np.ndarray  # (h, w) float32 in [0, 1]


def render_paths(data_root: str | Path, split: str = "train") -> list[tuple[Path, Path]]:
    """(colour, mask) paths of every view of the shapes in ``split`` of data/{chair,table,bed}."""
    pairs = []
    for category_dir in sorted(Path(data_root).iterdir()):
        split_file = category_dir / "split.json"
        if not split_file.is_file():
            continue
        for shape in json.loads(split_file.read_text())[split]:
            for colour in sorted((category_dir / shape).glob("*_color.png")):
                pairs.append((colour, colour.with_name(colour.name.replace("_color", "_mask"))))
    return pairs


def load_cutout(colour: Path, mask: Path) -> Cutout:
    rgb = cv2.cvtColor(cv2.imread(str(colour), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    alpha = cv2.imread(str(mask), cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255.0
    ys, xs = np.nonzero(alpha > 0.5)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    return Cutout(rgb[y0:y1, x0:x1], alpha[y0:y1, x0:x1])


def _floor(rng, textures: Textures, h: int, w: int, horizon: int) -> np.ndarray:
    """A floor plane seen in perspective: a texture warped onto the trapezoid below the horizon."""
    kind = rng.choice(["wood", "fabric", "tiles", "plain"], p=[0.5, 0.25, 0.15, 0.1])
    side = 512
    if kind == "tiles":
        cell = int(rng.integers(24, 96))
        base = rng.uniform(80, 230, 3)
        other = np.clip(base + rng.normal(0, 40, 3), 0, 255)
        yy, xx = np.mgrid[:side, :side] // cell
        plane = np.where(((yy + xx) % 2 == 0)[..., None], base, other).astype(np.float32)
        grout = ((np.mgrid[:side, :side] % cell) < 2).any(0)
        plane[grout] *= 0.7
    elif kind == "plain":
        plane = np.full((side, side, 3), rng.uniform(60, 200, 3), np.float32)
    else:
        plane = tile(textures.pick(rng, "wood" if kind == "wood" else "fabric"), side, side, rng.uniform(60, 200))
    depth = rng.uniform(0.15, 0.45)  # how much the far edge shrinks: the camera's height over the floor
    src = np.float32([[0, 0], [side, 0], [side, side], [0, side]])
    spread = w * rng.uniform(0.3, 1.2)
    dst = np.float32([[w / 2 - spread * depth, horizon], [w / 2 + spread * depth, horizon],
                      [w / 2 + spread * 2.5, h * 1.6], [w / 2 - spread * 2.5, h * 1.6]])
    matrix = cv2.getPerspectiveTransform(src, dst)
    return cv2.warpPerspective(plane, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def _rug(rng, textures: Textures, image: np.ndarray, horizon: int) -> None:
    """A patterned rug on the floor, often brighter and more colourful than anything else."""
    h, w = image.shape[:2]
    pattern = tile(textures.pick(rng, "fabric"), h, w, rng.uniform(20, 120))
    if rng.random() < 0.6:  # bold colours: stripes or blobs of saturated hues
        blobs = rng.uniform(0, 255, (int(rng.integers(3, 9)), int(rng.integers(3, 9)), 3)).astype(np.float32)
        interp = cv2.INTER_NEAREST if rng.random() < 0.5 else cv2.INTER_CUBIC
        pattern = 0.35 * pattern + 0.65 * cv2.resize(blobs, (w, h), interpolation=interp)
    shape = np.zeros((h, w), np.uint8)
    cx, cy = int(rng.uniform(0.2, 0.8) * w), int(rng.uniform(horizon + 0.2 * (h - horizon), h))
    axes = (int(rng.uniform(0.25, 0.7) * w), int(rng.uniform(0.1, 0.35) * h))
    if rng.random() < 0.5:
        cv2.ellipse(shape, (cx, cy), axes, 0, 0, 360, 1, -1)
    else:
        cv2.rectangle(shape, (cx - axes[0], cy - axes[1]), (cx + axes[0], cy + axes[1]), 1, -1)
    shape[:horizon] = 0
    m = shape.astype(bool)
    image[m] = pattern[m]


def _wall(rng, textures: Textures, h: int, w: int) -> np.ndarray:
    colour = rng.uniform(120, 250, 3).astype(np.float32)
    wall = np.empty((h, w, 3), np.float32)
    wall[:] = colour
    if rng.random() < 0.35:  # plaster, wallpaper or panelling
        texture = tile(textures.pick(rng), h, w, rng.uniform(30, 160))
        wall = wall * 0.6 + texture * 0.4
    y = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    x = np.linspace(-1, 1, w, dtype=np.float32)[None, :, None]
    light = 1.0 - rng.uniform(0, 0.3) * (x * rng.choice([-1, 1]) + 1) / 2 - rng.uniform(0, 0.15) * y
    return wall * light


def _wall_things(rng, textures: Textures, image: np.ndarray, horizon: int) -> None:
    """Windows (bright, with bars), framed pictures, curtains, a skirting board."""
    h, w = image.shape[:2]
    for _ in range(int(rng.integers(0, 4))):
        kind = rng.choice(["window", "picture", "curtain", "shelf"], p=[0.3, 0.35, 0.2, 0.15])
        x0 = int(rng.uniform(-0.1, 0.9) * w)
        bw = int(rng.uniform(0.08, 0.4) * w)
        y0 = int(rng.uniform(0.0, 0.5) * horizon)
        bh = int(rng.uniform(0.2, 0.9) * max(horizon - y0, 8))
        if kind == "curtain":
            y0, bh = 0, horizon + int(rng.uniform(0, 0.1) * h)
            folds = 0.75 + 0.25 * np.sin(np.linspace(0, rng.uniform(8, 30), max(bw, 1)))[None, :, None]
            patch = tile(textures.pick(rng, "fabric"), bh, max(bw, 1), rng.uniform(20, 80)) * folds
        elif kind == "window":
            patch = np.full((bh, max(bw, 1), 3), rng.uniform(215, 255), np.float32)
            patch += rng.normal(0, 8, (1, 1, 3)).astype(np.float32)
            for bar in range(1, int(rng.integers(1, 4))):
                patch[:, bar * patch.shape[1] // 3: bar * patch.shape[1] // 3 + 2] = rng.uniform(40, 200)
            patch[bh // 2: bh // 2 + 2] = rng.uniform(40, 200)
        elif kind == "picture":
            blobs = rng.uniform(0, 255, (int(rng.integers(2, 6)), int(rng.integers(2, 6)), 3)).astype(np.float32)
            patch = cv2.resize(blobs, (max(bw, 1), max(bh, 1)), interpolation=cv2.INTER_CUBIC)
            frame = max(1, int(0.06 * min(bw, bh)))
            patch[:frame], patch[-frame:], patch[:, :frame], patch[:, -frame:] = (rng.uniform(10, 240),) * 4
        else:  # a shelf with things on it
            patch = tile(textures.pick(rng, "wood"), max(bh // 6, 3), max(bw, 1), rng.uniform(20, 80))
            bh = patch.shape[0]
        ys, xs = slice(max(y0, 0), min(y0 + bh, h)), slice(max(x0, 0), min(x0 + bw, w))
        if ys.stop > ys.start and xs.stop > xs.start:
            image[ys, xs] = patch[ys.start - y0: ys.stop - y0, xs.start - x0: xs.stop - x0]
    if rng.random() < 0.5:  # skirting board along the horizon
        image[max(horizon - int(0.02 * h) - 2, 0): horizon] = rng.uniform(150, 255)


def _paste(image: np.ndarray, cutout: Cutout, x: int, y: int, size: int) -> np.ndarray:
    """Paste ``cutout`` scaled to ``size`` px tall with its top-left at (x, y); returns its alpha
    over the whole image (clipped at the borders)."""
    h, w = image.shape[:2]
    scale = size / cutout.rgb.shape[0]
    ow, oh = max(1, round(cutout.rgb.shape[1] * scale)), max(1, round(cutout.rgb.shape[0] * scale))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    rgb = cv2.resize(cutout.rgb, (ow, oh), interpolation=interp).astype(np.float32)
    alpha = np.clip(cv2.resize(cutout.alpha, (ow, oh), interpolation=interp), 0, 1)
    full = np.zeros((h, w), np.float32)
    ys, xs = slice(max(y, 0), min(y + oh, h)), slice(max(x, 0), min(x + ow, w))
    if ys.stop <= ys.start or xs.stop <= xs.start:
        return full
    a = alpha[ys.start - y: ys.stop - y, xs.start - x: xs.stop - x]
    image[ys, xs] = rgb[ys.start - y: ys.stop - y, xs.start - x: xs.stop - x] * a[..., None] + image[ys, xs] * (1 - a[..., None])
    full[ys, xs] = a
    return full


def _recolour(rng, cutout: Cutout) -> Cutout:
    """The object in another colour, its shading kept: the world's renders are mostly mid-toned, and
    real photos show white bedding, cream plastic and pastel velvet that a net trained on them reads
    as wall or window."""
    if rng.random() >= RECOLOUR_SHARE:
        return cutout
    kind = rng.choice(["light", "pastel", "hue"], p=[0.4, 0.35, 0.25])
    if kind == "hue":
        hsv = cv2.cvtColor(cutout.rgb, cv2.COLOR_RGB2HSV)
        hsv[..., 0] = (hsv[..., 0].astype(np.int32) + int(rng.integers(20, 160))) % 180
        return Cutout(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), cutout.alpha)
    rgb = cutout.rgb.astype(np.float32)
    grey = rgb.mean(axis=2, keepdims=True)
    # Lifted towards white: 255 - (255 - v) * k keeps the shading's contrast at a smaller scale.
    k = rng.uniform(0.15, 0.5)
    light = 255.0 - (255.0 - grey) * k
    if kind == "pastel":
        light = light * rng.uniform(0.75, 1.0, 3).astype(np.float32)
    light = 0.8 * light + 0.2 * (255.0 - (255.0 - rgb) * k)  # a little of the material's own colour
    return Cutout(np.clip(light, 0, 255).astype(np.uint8), cutout.alpha)


def _shadow(rng, image: np.ndarray, alpha: np.ndarray) -> None:
    """The object's contact and cast shadow on the floor: background, darker."""
    h, w = image.shape[:2]
    ys, xs = np.nonzero(alpha > 0.5)
    if not len(ys):
        return
    shade = np.zeros((h, w), np.float32)
    bottom, left, right = ys.max(), xs.min(), xs.max()
    if rng.random() < 0.7:  # contact shadow: a flat ellipse at the feet
        axes = (max(2, int((right - left) * rng.uniform(0.45, 0.65))), max(2, int((ys.max() - ys.min()) * rng.uniform(0.04, 0.15))))
        cv2.ellipse(shade, ((left + right) // 2, int(bottom)), axes, 0, 0, 360, 1.0, -1)
    if rng.random() < 0.5:  # a cast shadow: the silhouette, sheared along the floor
        shear = rng.uniform(-1.2, 1.2)
        squash = rng.uniform(0.15, 0.5)
        matrix = np.float32([[1, shear * squash, -shear * squash * bottom], [0, squash, bottom * (1 - squash)]])
        shade = np.maximum(shade, cv2.warpAffine((alpha > 0.5).astype(np.float32), matrix, (w, h)))
    shade = cv2.GaussianBlur(shade, (0, 0), max(1.0, rng.uniform(0.01, 0.04) * w))
    image *= (1 - rng.uniform(0.25, 0.7) * shade * (1 - alpha))[..., None]


def _occluder(rng, textures: Textures, image: np.ndarray, mask: np.ndarray) -> None:
    """Something in front of the object (a coffee table, a plant, a vase): not the object."""
    h, w = image.shape[:2]
    ys, xs = np.nonzero(mask > 0.5)
    if not len(ys):
        return
    cx = int(rng.uniform(xs.min(), xs.max()))
    cy = int(rng.uniform(ys.min() + 0.4 * (ys.max() - ys.min()), h))
    rw, rh = int(rng.uniform(0.08, 0.3) * w), int(rng.uniform(0.08, 0.3) * h)
    shape = np.zeros((h, w), np.uint8)
    if rng.random() < 0.5:
        cv2.ellipse(shape, (cx, cy), (rw // 2, rh // 2), 0, 0, 360, 1, -1)
    else:
        cv2.rectangle(shape, (cx - rw // 2, cy - rh // 2), (cx + rw // 2, cy + rh // 2), 1, -1)
    m = shape.astype(bool)
    image[m] = tile(textures.pick(rng), h, w, rng.uniform(20, 100))[m] * rng.uniform(0.5, 1.1)
    mask[m] = 0.0


def _scene(rng, textures: Textures, h: int, w: int) -> tuple[np.ndarray, int, str]:
    kind = str(rng.choice(list(SCENE_WEIGHTS), p=list(SCENE_WEIGHTS.values())))
    if kind == "studio":
        _, square = sample_background(rng, max(h, w), str(rng.choice(["studio_white", "studio_colour"])))
        return square[:h, :w].astype(np.float32), h, kind
    if kind == "clutter":
        _, square = sample_background(rng, max(h, w), "clutter")
        image = square[:h, :w].astype(np.float32)
        for _ in range(int(rng.integers(2, 7))):  # out-of-focus textured things
            patch = tile(textures.pick(rng), h, w, rng.uniform(20, 120))
            blob = np.zeros((h, w), np.float32)
            cv2.ellipse(blob, (int(rng.uniform(0, w)), int(rng.uniform(0, h))),
                        (int(rng.uniform(0.05, 0.3) * w), int(rng.uniform(0.05, 0.3) * h)), 0, 0, 360, 1.0, -1)
            image = image * (1 - blob[..., None]) + patch * blob[..., None]
        return cv2.GaussianBlur(image, (0, 0), rng.uniform(1.0, 5.0)), int(0.7 * h), kind
    horizon = int(rng.uniform(0.25, 0.7) * h)
    image = _wall(rng, textures, h, w)
    _wall_things(rng, textures, image, horizon)
    image[horizon:] = _floor(rng, textures, h, w, horizon)[horizon:]
    if rng.random() < 0.5:
        _rug(rng, textures, image, horizon)
    return image, horizon, kind


def make_composite(
    rng: np.random.Generator, cutouts, textures: Textures, mix: CompositeMix = MIXES["rooms"]
) -> tuple[np.ndarray, np.ndarray, dict]:
    """One training picture: (h, w, 3) uint8, the object's (h, w) float32 alpha, and what was drawn.

    ``cutouts(rng) -> Cutout`` draws a random render's object.
    """
    aspect = float(np.exp(rng.uniform(np.log(0.6), np.log(2.2))))  # width / height, as photos come
    w, h = (MAX_SIDE, int(MAX_SIDE / aspect)) if aspect >= 1 else (int(MAX_SIDE * aspect), MAX_SIDE)
    image, horizon, kind = _scene(rng, textures, h, w)
    obj = _recolour(rng, cutouts(rng))
    oh, ow = obj.rgb.shape[:2]
    # The object's size: its box fills 35-95 % of the picture along its tighter direction.
    fill = rng.uniform(0.35, 0.95) if rng.random() < 1 - mix.frame_fill else rng.uniform(0.95, mix.frame_fill_max)
    size = int(fill * min(h, w * oh / ow))
    size = max(size, 16)
    ow_px = int(size * ow / oh)
    if rng.random() < mix.frame_cut:  # cut by the frame
        x = int(rng.uniform(*sorted((-0.1 * ow_px, w - 0.9 * ow_px))))  # wider than the frame: either side cut
    else:  # near the centre, as photographers frame
        x = int((w - ow_px) / 2 + rng.normal(0, 0.15) * max(w - ow_px, 1))
    low, high = (max(horizon, size), h + 0.05 * size) if kind == "room" else (size, h + 1)
    y_bottom = int(rng.uniform(min(low, high - 1), high))  # a frame-filling object reaches the bottom
    y = min(y_bottom, h + size // 10) - size
    y = max(y, -size // 10)
    drawn = {"scene": kind, "fill": round(float(fill), 3), "distractors": 0, "occluder": False, "props": 0}
    for _ in range(int(rng.integers(0, 4)) if kind == "room" else 0):  # other furniture behind
        other = cutouts(rng)
        # Smaller and off to a side: the photo's subject is the big, central piece.
        osize = int(size * rng.uniform(0.25, 0.6))
        side = rng.choice([-1, 1])
        ox = int(w / 2 + side * rng.uniform(0.25, 0.75) * w - osize / 2)
        oy = int(rng.uniform(horizon - 0.7 * osize, horizon + 0.2 * (h - horizon))) if horizon < h else int(rng.uniform(0, h))
        _paste(image, other, ox, oy, max(osize, 8))
        drawn["distractors"] += 1
    alpha = _paste(image.copy(), obj, x, y, size)  # where it will be, to cast its shadow first
    if kind != "studio" or rng.random() < 0.7:
        _shadow(rng, image, alpha)
    alpha = _paste(image, obj, x, y, size)
    if mix.props and rng.random() < mix.props:
        drawn["props"] = add_props(rng, textures, image, alpha)
    if kind == "room" and rng.random() < 0.25:
        _occluder(rng, textures, image, alpha)
        drawn["occluder"] = True
    if rng.random() < 0.2:  # an unlit corner of the room: the object dimmer than the scene
        image *= rng.uniform(0.6, 1.0)
    rgb = np.clip(image + 0.5, 0, 255).astype(np.uint8)
    rgb, _ = photo_degrade(rgb, rng, strength=float(rng.uniform(0.3, 1.0)))
    return rgb, alpha, drawn
