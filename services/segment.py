"""Separating the object from its background in a photo without an alpha cut-out.

In-the-wild product photos are mostly shot on white or plain backdrops, with the object
framed inside the picture, so the image border is a good sample of the background:

1. Work on a copy whose longest side is ``WORK_SIDE`` px (GrabCut's cost grows with the pixels).
2. Cluster the border's colours (CIELAB) into a few modes: a backdrop's gradient, or a wall
   and a floor. Modes with little support are dropped: they are most likely the object
   where it touches the frame, not the background.
3. A pixel's distance to the nearest mode, thresholded relative to the border's own spread,
   gives a first foreground; a small opening removes specks.
4. GrabCut refines it, seeded from that: the border is definite background, clear
   foreground definite foreground, the rest probable either way.
5. Keep the connected components that hold most of the foreground, fill only tiny holes
   (furniture has real holes between legs and slats), and upscale the mask smoothly.
"""

from __future__ import annotations

import cv2
import numpy as np

WORK_SIDE = 256  # longest side of the working copy: the renders' size; 320 cost 1.5x for no IoU
BORDER = 0.02  # width of the border strip sampled as background, as a share of the longest side
MODES = 6  # colour modes of the background model
MIN_MODE_SHARE = 0.04  # border modes below this share of the border are not trusted as background
L_WEIGHT = 0.5  # lightness matters less than chroma: backdrops fall off in brightness, not in hue
MIN_THRESHOLD = 7.0  # CIELAB units: below this a pixel is never foreground on colour alone
SURE_FACTOR = 2.5  # distance above SURE_FACTOR * threshold seeds GrabCut as definite foreground
BUSY_THRESHOLD = 14.0  # a colour threshold above this means a busy background (clutter, not a backdrop)
MIN_DETAIL = 1.5  # high-pass energy (CIELAB units) that always counts as detail
DETAIL_FACTOR = 3.0  # detail above this multiple of the border's own is the object's
GRABCUT_ITERS = 2  # a third iteration changed the mean IoU by under 0.005
KEEP_SHARE = 0.02  # components under this share of the largest one are specks
HOLE_SHARE = 0.0005  # holes under this share of the image are noise inside the object, filled


def _lab(rgb: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8 sRGB -> (h, w, 3) float32 CIELAB with L scaled by ``L_WEIGHT``."""
    lab = cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
    lab[..., 0] *= L_WEIGHT
    return lab


def _detail(lab: np.ndarray) -> np.ndarray:
    """(h, w) float32 local high-frequency energy: the sharp object against an out-of-focus background."""
    high = np.abs(lab - cv2.GaussianBlur(lab, (0, 0), 3.0)).sum(-1)
    return cv2.GaussianBlur(high, (0, 0), 2.0)


def _border_mask(h: int, w: int, width: int) -> np.ndarray:
    border = np.zeros((h, w), bool)
    border[:width], border[-width:], border[:, :width], border[:, -width:] = True, True, True, True
    return border


def _distance_to_blends(lab: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(h, w) distance of every pixel to the nearest mode or blend of two modes.

    Blends matter: a soft horizon between wall and floor, or a backdrop's gradient, passes
    through colours between two modes that are as much background as the modes themselves.
    """
    m = len(centres)
    i, j = np.triu_indices(m, k=0)  # pairs (i, i) are the modes themselves
    start, direction = centres[i], centres[j] - centres[i]  # (p, 3)
    length2 = np.maximum((direction**2).sum(-1), 1e-6)  # (p,)
    # |x - (s + t d)|² = |x - s|² - 2 t (x - s).d + t² |d|², accumulated channel by channel into
    # (n, p) arrays: no (n, p, 3) temporaries, and no BLAS call (its threads only contend at this size).
    pixels = lab.reshape(-1, 3)  # (n, 3)
    along = np.zeros((len(pixels), len(start)), np.float32)  # (x - s) . d
    to_start2 = np.zeros_like(along)  # |x - s|²
    for c in range(3):
        offset = pixels[:, c : c + 1] - start[:, c]  # (n, p)
        along += offset * direction[:, c]
        to_start2 += offset * offset
    t = np.clip(along / length2, 0.0, 1.0)
    distance2 = to_start2 - t * (2.0 * along - t * length2)
    distance = np.sqrt(np.maximum(distance2.min(-1), 0.0))  # (n,)
    return distance.reshape(lab.shape[:2])


def _background_distance(lab: np.ndarray, border: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Distance of every pixel to the border's colour modes.

    Returns
    -------
    distance : (h, w) float32
        CIELAB distance (weighted L) to the nearest trusted mode.
    trusted : (h, w) bool
        Border pixels that belong to a trusted mode (definite background).
    threshold : float
        Foreground threshold on ``distance``.
    """
    samples = lab[border]  # (n, 3)
    k = min(MODES, len(samples))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    # k-means++ draws its first centres from OpenCV's global RNG: seed it, or the mask depends on what ran
    # before (the same photo gave a different mask after another photo's GrabCut).
    cv2.setRNGSeed(0)
    _, labels, centres = cv2.kmeans(samples, k, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    labels = labels.ravel()
    share = np.bincount(labels, minlength=k) / len(labels)
    keep = share >= MIN_MODE_SHARE
    centres = centres[keep]  # (m, 3)
    distance = _distance_to_blends(lab, centres)
    trusted = np.zeros_like(border)
    trusted[border] = keep[labels]
    spread = float(np.percentile(distance[trusted], 95)) if trusted.any() else 0.0
    threshold = max(MIN_THRESHOLD, 2.0 * spread)
    return distance.astype(np.float32), trusted, threshold


def _keep_main_components(mask: np.ndarray) -> np.ndarray:
    """Drop specks: components under ``KEEP_SHARE`` of the largest. Thin legs that stay attached survive."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return mask
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.concatenate([[False], areas >= KEEP_SHARE * areas.max()])
    return keep[labels]


def _fill_holes(mask: np.ndarray, max_share: float = 1.0) -> np.ndarray:
    """Fill background islands smaller than ``max_share`` of the image that do not touch the border."""
    inverse = (~mask).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(inverse, connectivity=4)
    if count <= 1:
        return mask
    h, w = mask.shape
    x, y, bw, bh, area = (stats[1:, i] for i in range(5))
    inside = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    fill = np.concatenate([[False], inside & (area < max_share * h * w)])
    return mask | fill[labels]


def _working_copy(rgb: np.ndarray) -> np.ndarray:
    """The photo shrunk so its longest side is at most WORK_SIDE (unchanged when smaller)."""
    h, w = rgb.shape[:2]
    scale = min(1.0, WORK_SIDE / max(h, w))
    if scale == 1.0:
        return rgb
    return cv2.resize(rgb, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)


def _full_size(mask: np.ndarray, h: int, w: int) -> np.ndarray:
    """A working-copy mask back at the photo's size."""
    if mask.shape == (h, w):
        return mask
    # Linear upscaling of the 0/1 mask and a 0.5 cut keeps edges (and thin legs) smooth.
    return cv2.resize(mask.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) > 0.5


def _grabcut(rgb: np.ndarray, rough: np.ndarray, sure: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Refine ``rough`` with GrabCut.

    rgb : (h, w, 3) uint8; rough, sure, background : (h, w) bool seeds (probable and definite
    foreground, definite background) -> (h, w) bool. GrabCut sees the whole image: cropping
    it to the rough foreground was faster but lost IoU, as the background model then misses
    the colours far from the object.
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    sure = cv2.erode(sure.astype(np.uint8), kernel).astype(bool) & rough
    seeds = np.where(rough, cv2.GC_PR_FGD, cv2.GC_PR_BGD).astype(np.uint8)
    seeds[sure] = cv2.GC_FGD
    seeds[background] = cv2.GC_BGD
    return grabcut_seeded(rgb, seeds)


def grabcut_seeded(rgb: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """GrabCut from a (h, w) uint8 map of cv2.GC_* seeds -> (h, w) bool object mask."""
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    seeds = seeds.copy()
    # GrabCut seeds its colour models with k-means on OpenCV's global RNG: fix it, so the same photo
    # always gives the same mask (and the same transfer).
    cv2.setRNGSeed(0)
    try:
        cv2.grabCut(
            cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), seeds, None, bgd, fgd, GRABCUT_ITERS, cv2.GC_INIT_WITH_MASK
        )
    except cv2.error:  # GrabCut needs samples of both kinds; the seeds as they are are the best there is
        pass
    return (seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)


def separate_background(rgb: np.ndarray) -> np.ndarray:
    """Object mask of a photo on a plain-ish background.

    rgb : (h, w, 3) uint8 sRGB -> (h, w) bool, True on the object.
    """
    h, w = rgb.shape[:2]
    small = _working_copy(rgb)
    sh, sw = small.shape[:2]
    # No blur: it spreads the object by a pixel (thin legs get fat); JPEG noise raises the
    # border's spread instead, and with it the threshold.
    lab = _lab(small)
    border = _border_mask(sh, sw, max(2, round(BORDER * max(sh, sw))))
    distance, trusted, threshold = _background_distance(lab, border)

    rough = distance > threshold
    busy = threshold > BUSY_THRESHOLD
    if busy:
        # A busy (out-of-focus) background: colour alone misses object parts that share its tones,
        # so the sharp detail of the object counts too, and the seed's holes are filled: GrabCut
        # gives back the holes whose colours are the background's.
        detail = _detail(lab)
        detail_threshold = max(MIN_DETAIL, DETAIL_FACTOR * float(np.percentile(detail[border], 95)))
        rough |= detail > detail_threshold
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    rough = cv2.morphologyEx(rough.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
    if rough.sum() < 0.002 * sh * sw:
        return np.zeros((h, w), bool)
    if busy:
        rough = _fill_holes(rough)

    mask = _grabcut(small, rough, distance > SURE_FACTOR * threshold, trusted)
    mask = _fill_holes(_keep_main_components(mask), HOLE_SHARE)
    return _full_size(mask, h, w)


CENTRED_INSET = 0.04  # the framed-object fallback's margin, a share of each side
MIN_DETAIL_STD = 4.0  # Lab spread under which a picture is blank: nothing to separate


def separate_centred(rgb: np.ndarray) -> np.ndarray | None:
    """Object mask of a photo whose object fills the frame (a tight crop, a busy room around it),
    where the border is not background: GrabCut from a rectangle just inside the frame.

    Returns (h, w) bool, or None for a blank picture (nothing to separate).
    """
    h, w = rgb.shape[:2]
    small = _working_copy(rgb)
    sh, sw = small.shape[:2]
    if float(_lab(small).reshape(-1, 3).std(0).max()) < MIN_DETAIL_STD:
        return None
    dx, dy = max(1, round(CENTRED_INSET * sw)), max(1, round(CENTRED_INSET * sh))
    seeds = np.zeros((sh, sw), np.uint8)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(0)  # deterministic, as in _grabcut
    try:
        cv2.grabCut(
            cv2.cvtColor(small, cv2.COLOR_RGB2BGR), seeds, (dx, dy, sw - 2 * dx, sh - 2 * dy), bgd, fgd,
            GRABCUT_ITERS + 1, cv2.GC_INIT_WITH_RECT,
        )
    except cv2.error:
        return None
    mask = (seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)
    mask = _fill_holes(_keep_main_components(mask), HOLE_SHARE)
    return _full_size(mask, h, w)


def bench(path: str | None = None, repeats: int = 5) -> dict:
    """Time ``separate_background`` on a photo upscaled to 1024² and to 4000 x 3000.

    path : an RGB render or photo (e.g. a ``NN_color.png`` of ``tmt data build``); without
    one, a drawn stool on a studio backdrop.
    """
    import time

    if path:
        image = cv2.cvtColor(cv2.imread(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    else:
        from tmt.render.backgrounds import sample_background

        _, image = sample_background(np.random.default_rng(0), 256, "studio_white")
        cv2.circle(image, (128, 80), 50, (120, 70, 40), -1)  # seat
        for x in (90, 160):
            cv2.line(image, (x, 90), (x + (x - 128) // 3, 235), (60, 40, 30), 5)  # legs
    figures = {"source": path or "drawn stool"}
    for width, height in ((1024, 1024), (4000, 3000)):
        photo = cv2.resize(image, (width, height), interpolation=cv2.INTER_CUBIC)
        separate_background(photo)  # warm-up
        wall, cpu = [], []
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            separate_background(photo)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
        figures[f"{width}x{height}"] = {
            "wall_ms_median": round(1000 * float(np.median(wall)), 1),
            "wall_ms_min": round(1000 * min(wall), 1),
            "cpu_ms_median": round(1000 * float(np.median(cpu)), 1),
        }
    return figures


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(bench(sys.argv[1] if len(sys.argv) > 1 else None), indent=2))
