"""Fabric: woven (plain, twill, herringbone), knit, boucle and velvet."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import fbm, grid, smooth_noise, voronoi
from tmt.materials.spec import MaterialSpec
from tmt.materials.synth import Surface, mix, smoothstep


def _weave_up(fam: str, i: np.ndarray, j: np.ndarray, twill: int, band: int) -> np.ndarray:
    """True where the warp thread (column ``i``) floats over the weft (row ``j``).

    Every pattern's period divides the thread count, so the weave wraps at the tile edge.
    """
    if fam == "plain":
        return (i + j) % 2 == 0
    if fam == "herringbone":
        flip = (i // band) % 2 == 1
        i = np.where(flip, -i, i)  # twill direction reverses every `band` columns
    return (i + j) % twill < (twill + 1) // 2


def _woven(p: dict, fam: str, size: int, rng: np.random.Generator, u, v):
    n = p["threads"]
    x, y = u * n, v * n
    i, j = np.floor(x).astype(np.int32), np.floor(y).astype(np.int32)
    fx, fy = x - i, y - j
    up = _weave_up(fam, i, j, p["twill"], p["band"])
    across_warp = np.sqrt(np.clip(1 - (2 * fx - 1) ** 2, 0, 1))  # round thread cross-section
    across_weft = np.sqrt(np.clip(1 - (2 * fy - 1) ** 2, 0, 1))
    along_warp = np.sin(np.pi * fy)  # the float crowns between crossings
    along_weft = np.sin(np.pi * fx)
    h = np.where(up, 0.65 * across_warp + 0.35 * along_warp, 0.65 * across_weft + 0.35 * along_weft)
    warp_var = 1 + p["thread_var"] * rng.standard_normal(n).astype(np.float32)
    weft_var = 1 + p["thread_var"] * rng.standard_normal(n).astype(np.float32)
    # Fibres run along each thread: noise stretched along v for warp, along u for weft.
    fib_warp = smooth_noise(rng, size, size / 6, stretch=5.0, angle=np.pi / 2)
    fib_weft = smooth_noise(rng, size, size / 6, stretch=5.0)
    fib = np.where(up, fib_warp, fib_weft)
    slub = p["slub"] * smooth_noise(rng, size, n / 2, stretch=8.0)
    col = np.where(
        up[..., None],
        np.asarray(p["warp_color"], np.float32) * warp_var[i][..., None],
        np.asarray(p["weft_color"], np.float32) * (weft_var[j] * (1 + 0.15 * slub))[..., None],
    )
    shade = 0.62 + 0.38 * h + 0.06 * p["fuzz"] * fib
    return col * shade[..., None], h + 0.08 * fib


def _knit(p: dict, size: int, rng: np.random.Generator, u, v):
    n = p["threads"]
    x, y = u * n, v * n
    i, j = np.floor(x).astype(np.int32), np.floor(y).astype(np.int32)
    fx, fy = x - i, y - j
    # Stockinette: each stitch is a V of two slanted legs meeting at the bottom of the cell.
    spread = 0.38 * (1 - fy) + 0.08
    d = np.minimum(np.abs(fx - (0.5 - spread)), np.abs(fx - (0.5 + spread)))
    leg = np.sqrt(np.clip(1 - (d / 0.24) ** 2, 0, 1)) * (0.75 + 0.25 * np.sin(np.pi * fy))
    fib = smooth_noise(rng, size, size / 8, stretch=3.0, angle=1.2)
    var = 1 + p["thread_var"] * rng.standard_normal(n).astype(np.float32)[j]
    col = mix(p["warp_color"], p["weft_color"], smoothstep(0.8, 1.6, smooth_noise(rng, size, n / 3)))
    shade = 0.5 + 0.5 * leg + 0.05 * fib
    return col * (shade * var)[..., None], leg + 0.06 * fib


def _boucle(p: dict, size: int, rng: np.random.Generator, u, v):
    f1, _, _ = voronoi(rng, size, p["threads"])
    bumps = np.clip(1 - f1, 0, 1) ** 1.5
    curls = 1 - np.abs(smooth_noise(rng, size, p["threads"] * 1.2))
    loops = np.clip(curls, 0, 1) ** 6
    h = 0.55 * bumps + 0.45 * loops
    flecks = smoothstep(0.9, 1.4, smooth_noise(rng, size, p["threads"] * 0.8))
    col = mix(p["warp_color"], p["weft_color"], flecks)
    return col * (0.6 + 0.45 * h)[..., None], h


def _velvet(p: dict, size: int, rng: np.random.Generator, u, v):
    crush = fbm(rng, size, 3.0, octaves=4, stretch=2.0, angle=float(rng.uniform(0, np.pi)))
    pile = smooth_noise(rng, size, size / 4)
    col = np.asarray(p["warp_color"], np.float32) * (1 + 0.12 * crush + 0.04 * pile)[..., None]
    return col, 0.3 * crush + 0.2 * pile


def synthesize(spec: MaterialSpec, size: int, rng: np.random.Generator) -> Surface:
    """Fabric surface: thread-level albedo and height, high roughness, no metal."""
    p = spec.params
    fam = spec.family
    u, v = grid(size)
    if fam in ("plain", "twill", "herringbone"):
        col, h = _woven(p, fam, size, rng, u, v)
    elif fam == "knit":
        col, h = _knit(p, size, rng, u, v)
    elif fam == "boucle":
        col, h = _boucle(p, size, rng, u, v)
    else:
        col, h = _velvet(p, size, rng, u, v)
    rough = p["roughness"] + 0.04 * smooth_noise(rng, size, 16)
    return Surface(
        albedo=np.clip(col, 0, 1),
        roughness=np.clip(rough, 0.3, 1),
        metalness=np.zeros_like(u),
        height=h.astype(np.float32) / p["threads"],  # thread-scale relief: slopes stay O(1)
        bump=p["bump"] * 60,
    )
