"""Things that stand on furniture in real photos: vases, books, lamps, screens, plants, people.

The object mask must leave them out: a vase on a sofa's seat or a monitor on a desk is not the
sofa or the desk, and the material network reads whatever the mask keeps (a cut-out that keeps a
monitor on a desk's top reads the top as metal). Each prop is a flat silhouette, filled with a
library texture or a plain colour and shaded across, drawn resting on the object's upper outline
(a seat, a tabletop, a mattress), so it covers the object and sometimes the wall behind it.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from training.object_mask.textures import tile

PROP_KINDS = {"vase": 0.22, "books": 0.14, "screen": 0.16, "lamp": 0.1, "plant": 0.16, "person": 0.22}
# (height as a share of the object's, width as a share of the prop's own height)
PROP_SIZES = {"vase": ((0.12, 0.5), (0.3, 0.7)), "books": ((0.04, 0.15), (1.5, 4.0)),
              "screen": ((0.25, 0.7), (1.1, 1.8)), "lamp": ((0.3, 0.8), (0.3, 0.6)),
              "plant": ((0.2, 0.7), (0.5, 1.0)), "person": ((0.6, 1.2), (0.3, 0.5))}


def _vase(rng, h: int, w: int) -> np.ndarray:
    """A turned profile: a smooth random radius along the height, mirrored."""
    ctrl = rng.uniform(0.2, 1.0, int(rng.integers(3, 7)))
    radius = np.interp(np.linspace(0, 1, h), np.linspace(0, 1, len(ctrl)), ctrl)
    return np.abs(np.linspace(-1, 1, w))[None, :] <= radius[:, None]


def _books(rng, h: int, w: int) -> np.ndarray:
    """A stack of 1-4 books, each a little narrower or offset."""
    mask = np.zeros((h, w), bool)
    count = int(rng.integers(1, 5))
    edges = np.linspace(0, h, count + 1).astype(int)
    for top, bottom in itertools.pairwise(edges):
        width = int(w * rng.uniform(0.7, 1.0))
        left = int(rng.uniform(0, w - width + 1))
        mask[top:bottom, left:left + width] = True
    return mask


def _screen(rng, h: int, w: int) -> np.ndarray:
    """A monitor or a laptop's lid: a panel on a stand, or on a thin base."""
    mask = np.zeros((h, w), bool)
    panel = int(h * rng.uniform(0.7, 0.9))
    mask[:panel] = True
    if rng.random() < 0.5:  # a stand and a foot
        stem = max(1, int(w * rng.uniform(0.05, 0.12)))
        mask[panel:, w // 2 - stem: w // 2 + stem + 1] = True
        mask[h - max(1, (h - panel) // 4):, w // 4: 3 * w // 4] = True
    else:  # a laptop's base, seen from above
        mask[panel:] = True
    return mask


def _lamp(rng, h: int, w: int) -> np.ndarray:
    """A shade over a thin stem on a round foot."""
    mask = np.zeros((h, w), bool)
    shade = int(h * rng.uniform(0.25, 0.45))
    top = rng.uniform(0.4, 0.8)
    for y in range(shade):
        half = (top + (1 - top) * y / max(shade - 1, 1)) * w / 2
        mask[y, int(w / 2 - half): int(w / 2 + half) + 1] = True
    stem = max(1, int(w * 0.04))
    mask[shade:, w // 2 - stem: w // 2 + stem + 1] = True
    cv2.ellipse(mask.view(np.uint8), (w // 2, h - 2), (w // 3, max(1, h // 30)), 0, 0, 360, 1, -1)
    return mask


def _plant(rng, h: int, w: int) -> np.ndarray:
    """A pot with leaves above it: a cluster of ellipses."""
    mask = np.zeros((h, w), np.uint8)
    pot = int(h * rng.uniform(0.2, 0.4))
    cv2.rectangle(mask, (int(w * 0.3), h - pot), (int(w * 0.7), h - 1), 1, -1)
    for _ in range(int(rng.integers(6, 16))):
        centre = (int(rng.uniform(0.1, 0.9) * w), int(rng.uniform(0.05, 0.75) * h))
        axes = (max(1, int(rng.uniform(0.05, 0.25) * w)), max(1, int(rng.uniform(0.03, 0.12) * h)))
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return mask.astype(bool)


def _person(rng, h: int, w: int) -> np.ndarray:
    """Someone sitting or leaning: a head, a torso, arms and legs, seen from the front."""
    mask = np.zeros((h, w), np.uint8)
    head = max(2, int(h * 0.08))
    cv2.ellipse(mask, (w // 2, head + 1), (max(1, int(head * 0.8)), head), 0, 0, 360, 1, -1)
    shoulders, hips = int(h * 0.18), int(h * rng.uniform(0.5, 0.6))
    cv2.rectangle(mask, (int(w * 0.2), shoulders), (int(w * 0.8), hips), 1, -1)
    arm = max(1, int(w * 0.1))
    for x in (int(w * 0.1), int(w * 0.9)):
        cv2.line(mask, (x, shoulders + arm), (int(x + rng.uniform(-0.1, 0.1) * w), hips), 1, 2 * arm)
    for x in (int(w * 0.35), int(w * 0.65)):
        cv2.line(mask, (w // 2, hips), (int(x + rng.uniform(-0.2, 0.2) * w), h - 1), 1, max(2, int(w * 0.2)))
    return mask.astype(bool)


SILHOUETTES = {"vase": _vase, "books": _books, "screen": _screen, "lamp": _lamp, "plant": _plant, "person": _person}


def _fill(rng, textures, kind: str, h: int, w: int) -> np.ndarray:
    """The prop's colours: screens dark, plants green, people with skin and clothes; the rest a
    library texture or a glaze, shaded darker towards its sides like a rounded thing."""
    if kind == "screen":
        fill = np.full((h, w, 3), rng.uniform(5, 60), np.float32) + rng.normal(0, 4, 3).astype(np.float32)
        if rng.random() < 0.4:  # switched on: something bright on the panel
            inset = (slice(int(h * 0.08), int(h * 0.7)), slice(int(w * 0.06), int(w * 0.94)))
            fill[inset] = rng.uniform(80, 250, 3).astype(np.float32)
    elif kind == "plant":
        hsv = np.uint8([[[rng.integers(30, 80), rng.integers(80, 230), rng.integers(40, 180)]]])
        leaf = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)
        fill = np.empty((h, w, 3), np.float32)
        fill[:] = leaf
        fill *= rng.uniform(0.7, 1.2, (h, w, 1)).astype(np.float32)
    elif kind == "person":
        fill = tile(textures.pick(rng, "fabric"), h, w, rng.uniform(10, 40)) * rng.uniform(0.4, 1.1)
        fill[: int(h * 0.17)] = rng.choice([[224, 172, 140], [198, 134, 96], [141, 85, 56], [90, 56, 37]]) * rng.uniform(0.7, 1.1)
    elif rng.random() < 0.5:
        fill = tile(textures.pick(rng), h, w, rng.uniform(10, 60))
    else:
        fill = np.empty((h, w, 3), np.float32)
        fill[:] = rng.uniform(10, 250, 3)
    across = np.cos(np.linspace(-1.2, 1.2, w, dtype=np.float32)) ** rng.uniform(0.2, 1.0)
    fill = fill * (0.55 + 0.45 * across)[None, :, None]
    if kind in ("vase", "lamp") and rng.random() < 0.5:  # a glaze's highlight
        x = int(rng.uniform(0.25, 0.45) * w)
        fill[:, x: x + max(1, w // 12)] = np.minimum(fill[:, x: x + max(1, w // 12)] + 90, 255)
    return np.clip(fill, 0, 255)


def add_props(rng, textures, image: np.ndarray, mask: np.ndarray) -> int:
    """Draw 1-3 props resting on the object's upper outline, in place; the object's ``mask`` loses
    what they cover. Returns how many were drawn."""
    h, w = image.shape[:2]
    ys, xs = np.nonzero(mask > 0.5)
    if len(ys) < 50:
        return 0
    x0, x1, obj_h = xs.min(), xs.max(), ys.max() - ys.min() + 1
    drawn = 0
    for _ in range(int(rng.integers(1, 4))):
        kind = str(rng.choice(list(PROP_KINDS), p=list(PROP_KINDS.values())))
        (h_lo, h_hi), (w_lo, w_hi) = PROP_SIZES[kind]
        ph = max(6, int(obj_h * rng.uniform(h_lo, h_hi)))
        pw = max(4, min(int(ph * rng.uniform(w_lo, w_hi)), int(0.6 * (x1 - x0))))  # smaller than the object
        cx = int(rng.uniform(x0 + 0.1 * (x1 - x0), x1 - 0.1 * (x1 - x0) + 1))
        column = np.nonzero(mask[:, min(cx, w - 1)] > 0.5)[0]
        if not len(column):
            continue
        # Resting on the object: its outline or further down its front (a seat in front of a back, a
        # tabletop's depth), never on the background between.
        bottom = int(rng.choice(column[column <= column.min() + 0.6 * obj_h]))
        if kind == "person":
            bottom += int(0.3 * ph)  # sitting: the legs hang in front of the seat
        top, left = bottom - ph, cx - pw // 2
        shape = SILHOUETTES[kind](rng, ph, pw)
        fill = _fill(rng, textures, kind, ph, pw)
        sy, sx = slice(max(top, 0), min(bottom, h)), slice(max(left, 0), min(left + pw, w))
        if sy.stop <= sy.start or sx.stop <= sx.start:
            continue
        cut = (slice(sy.start - top, sy.stop - top), slice(sx.start - left, sx.stop - left))
        where = shape[cut]
        image[sy, sx][where] = fill[cut][where]
        mask[sy, sx][where] = 0.0
        drawn += 1
    return drawn
