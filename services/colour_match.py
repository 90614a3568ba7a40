"""The photo's colour on the chosen materials (issue 13, colour that matches).

The material rule picks library materials, and a library material keeps its own colour: the orange
slipper chair came back a dull red knit, since no library material is within 33 Lab units of its
orange. Here each part takes a tint (``tmt.materials.tint``) that brings its render from the photo's
view to the colour of the photo where the photo segmentation (else P̂_s) puts its label.

The gain is read off the render itself: the part's rendered colour over its material's mean albedo
is the shading the studio light and the part's shape give it, and the gain is the photo's colour
over that shading times a material's albedo. So one render serves the chosen material and each
alternative (rendering is linear in the base colour). The photo's pixels are P̂_s's (the translation's
segmentation of the photo), not the part's projection at the estimated pose, which is where the
colour error is measured (``services.colour_check``): the check stays one that a wrong label fails.

The photo's lightness is only half trusted (``LIGHTNESS_SHARE``): it is the light's and the camera's
exposure as much as the material's. On benchmark pairs, whose truth is known, the full gain took the mean
L2-Lab from 15.1 to 14.1 and left 36 % of the results farther from the truth; its chromaticity alone or
with half its lightness gave 13.8, half its lightness leaving 25 % farther (docs/ablations.md).

Wood and metal keep colours that wood and metal have: their tinted colour stays within ``GAMUT_LAB``
of some library material of their category (a wall leaking into the photo's object mask turned a pine
chair's back green). Fabric, leather and plastic are dyed any colour, so the photo's is taken.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from skimage.color import lab2rgb, rgb2lab

from tmt.materials.noise import linear_to_srgb, srgb_to_linear
from tmt.materials.tint import Tint, as_tint

MIN_COLOUR_PX = 24  # fewer pixels of a label in the photo, or of its parts in the render: no tint
LIGHTNESS_SHARE = 0.5  # the share of the photo's lightness change taken (its chromaticity is taken whole)
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 weights of linear RGB
NATURAL = ("wood", "metal")  # categories whose tint stays near their library colours
GAMUT_LAB = 10.0  # how far (CIE Lab) from the nearest library colour of its category a wood or metal may go

Gamut = Callable[[int], np.ndarray | None]  # material id -> (K, 3) Lab its tinted colour stays near, or None


def _lab(linear: np.ndarray) -> np.ndarray:
    return rgb2lab(linear_to_srgb(linear)[None, None].astype(np.float64))[0, 0]


def _linear(lab: np.ndarray) -> np.ndarray:
    return srgb_to_linear(lab2rgb(np.asarray(lab, np.float64)[None, None])[0, 0])


def within_gamut(linear: np.ndarray, references: np.ndarray, radius: float = GAMUT_LAB) -> np.ndarray:
    """The linear-RGB colour moved towards its nearest reference (Lab) until it is ``radius`` from it."""
    lab = _lab(linear)
    distances = np.linalg.norm(references - lab, axis=1)
    nearest = int(np.argmin(distances))
    if distances[nearest] <= radius:
        return linear
    moved = references[nearest] + (lab - references[nearest]) * (radius / distances[nearest])
    return _linear(moved)


def photo_gain(gain: np.ndarray) -> Tint | None:
    """The gain with its luminance raised to ``LIGHTNESS_SHARE`` and its chromaticity kept, as a tint."""
    luminance = float(LUMINANCE @ gain)
    if not np.isfinite(luminance) or luminance <= 0:
        return None
    return as_tint(gain / luminance * luminance**LIGHTNESS_SHARE)


def median_linear(rgb: np.ndarray, where: np.ndarray) -> np.ndarray:
    """(3,) the median linear RGB of an sRGB uint8 image over ``where``."""
    return np.median(srgb_to_linear(rgb[where] / 255.0), axis=0)


def colour_tints(
    photo: np.ndarray,
    label_pixels: dict[str, np.ndarray],
    render: np.ndarray,
    parts_map: np.ndarray,
    part_labels: list[str],
    ranked: list[list[int]],
    albedo: Callable[[int], np.ndarray],
    gamut: Gamut = lambda material_id: None,
) -> list[list[Tint | None]]:
    """Per part, the tint of each of its ranked materials (None: the library's colour as it is).

    photo : (S, S, 3) uint8, the framed photo; render : (S, S, 3) uint8, the result from the photo's
        camera with the untinted materials, in the same frame; parts_map : (S, S) the part index shown
        at each pixel of the projection (-1: none).
    label_pixels : label -> (S, S) bool, the photo's pixels of that label (P̂_s on the object).
    ranked : per part, its chosen material then its alternatives. albedo : material id -> (3,) mean
        linear albedo of its base colour map. gamut : where a material's tinted colour must stay.
    """
    tints: list[list[Tint | None]] = [[None] * len(r) for r in ranked]
    groups: dict[tuple[str, int], list[int]] = {}  # the rule gives a label's parts one material
    for i, (label, ranks) in enumerate(zip(part_labels, ranked)):
        groups.setdefault((label, ranks[0]), []).append(i)
    for (label, chosen), members in groups.items():
        target = label_pixels.get(label)
        shown = np.isin(parts_map, members)
        if target is None or target.sum() < MIN_COLOUR_PX or shown.sum() < MIN_COLOUR_PX:
            continue
        wanted = median_linear(photo, target)
        shading = median_linear(render, shown) / np.maximum(albedo(chosen), 1e-4)
        for i in members:
            tints[i] = [_tint(wanted, np.maximum(albedo(m) * shading, 1e-4), gamut(m)) for m in ranked[i]]
    return tints


def _tint(wanted: np.ndarray, untinted: np.ndarray, references: np.ndarray | None) -> Tint | None:
    """The tint that takes a material rendered ``untinted`` (linear RGB) towards ``wanted``."""
    tint = photo_gain(wanted / untinted)
    if references is None:
        return tint
    tinted = untinted * (1.0 if tint is None else np.asarray(tint))
    return as_tint(within_gamut(tinted, references) / untinted)
