"""Periodic (tileable) noise and map helpers for procedural materials.

Everything here is periodic over the unit tile: spectral noise uses integer FFT
frequencies, cellular noise uses wrapped distances on a lattice that wraps, and
derivatives use ``np.roll``. Coordinates ``u`` (columns, x) and ``v`` (rows, y)
run over ``[0, 1)``; a map of size ``S`` samples them at ``i / S``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "fbm",
    "grid",
    "height_to_normal",
    "linear_to_srgb",
    "normalize",
    "sample_wrap",
    "smooth_noise",
    "srgb_to_linear",
    "to_uint8",
    "voronoi",
]


def grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Tile coordinates.

    Returns
    -------
    u, v : (size, size) float32
        ``u`` varies along columns, ``v`` along rows, both in ``[0, 1)``.
    """
    t = np.arange(size, dtype=np.float32) / size
    v, u = np.meshgrid(t, t, indexing="ij")
    return u, v


def _freqs(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer frequencies (cycles per tile) of an ``rfft2`` grid, as (ky, kx) broadcastable arrays."""
    ky = np.fft.fftfreq(size, 1.0 / size).astype(np.float32)[:, None]
    kx = np.fft.rfftfreq(size, 1.0 / size).astype(np.float32)[None, :]
    return ky, kx


def smooth_noise(
    rng: np.random.Generator,
    size: int,
    freq: float,
    stretch: float = 1.0,
    angle: float = 0.0,
) -> np.ndarray:
    """Gaussian-filtered white noise, periodic on the tile, zero mean and unit std.

    Parameters
    ----------
    freq : float
        Feature frequency in cycles per tile (larger = finer).
    stretch : float
        Anisotropy: features are ``stretch`` times longer along ``angle`` than across it.
    angle : float
        Direction of elongation in radians from the +u axis.

    Returns
    -------
    (size, size) float32
    """
    ky, kx = _freqs(size)
    c, s = np.cos(angle), np.sin(angle)
    along = kx * c + ky * s
    across = -kx * s + ky * c
    # Elongated features = compressed spectrum along the elongation direction.
    k2 = (along * stretch) ** 2 + across**2
    spectrum = np.exp(-k2 / (2.0 * max(freq, 1e-3) ** 2)).astype(np.float32)
    white = rng.standard_normal((size, size), dtype=np.float32)
    out = np.fft.irfft2(np.fft.rfft2(white) * spectrum, s=(size, size)).astype(np.float32)
    out -= out.mean()
    return out / (out.std() + 1e-8)


def fbm(
    rng: np.random.Generator,
    size: int,
    freq: float,
    octaves: int = 4,
    gain: float = 0.5,
    stretch: float = 1.0,
    angle: float = 0.0,
) -> np.ndarray:
    """Fractal sum of :func:`smooth_noise` octaves (frequency doubling), unit std.

    Returns
    -------
    (size, size) float32
    """
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for o in range(octaves):  # a handful of octaves, each a full-array FFT
        f = freq * 2.0**o
        if f > size / 2:
            break
        out += amp * smooth_noise(rng, size, f, stretch, angle)
        amp *= gain
    out -= out.mean()
    return out / (out.std() + 1e-8)


def voronoi(
    rng: np.random.Generator, size: int, cells: int, jitter: float = 0.9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Periodic cellular (Worley) noise on a jittered ``cells x cells`` lattice that wraps.

    Returns
    -------
    f1, f2 : (size, size) float32
        Distances to the nearest and second-nearest feature point, in cell units.
    cell : (size, size) int32
        Index (``0 .. cells**2 - 1``) of the nearest feature point's cell.
    """
    cells = max(int(cells), 1)
    offsets = rng.uniform(0.5 - jitter / 2, 0.5 + jitter / 2, (cells, cells, 2)).astype(np.float32)
    u, v = grid(size)
    gx = u * cells
    gy = v * cells
    cx = np.floor(gx).astype(np.int32)
    cy = np.floor(gy).astype(np.int32)
    d_all = []
    id_all = []
    for dy in (-1, 0, 1):  # 3x3 neighbourhood: 9 whole-array passes, no per-pixel loop
        for dx in (-1, 0, 1):
            nx = cx + dx
            ny = cy + dy
            wx = np.mod(nx, cells)
            wy = np.mod(ny, cells)
            px = nx + offsets[wy, wx, 0]
            py = ny + offsets[wy, wx, 1]
            d_all.append(np.hypot(gx - px, gy - py))
            id_all.append(wy * cells + wx)
    d = np.stack(d_all)  # (9, S, S)
    ids = np.stack(id_all)
    order = np.argsort(d, axis=0)[:2]
    f1 = np.take_along_axis(d, order[:1], 0)[0]
    f2 = np.take_along_axis(d, order[1:2], 0)[0]
    cell = np.take_along_axis(ids, order[:1], 0)[0]
    return f1.astype(np.float32), f2.astype(np.float32), cell.astype(np.int32)


def sample_wrap(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear lookup with wrap-around (for domain warping).

    Parameters
    ----------
    img : (S, S) or (S, S, C) float32
    x, y : (H, W) float32
        Pixel coordinates (column, row); any real value, wrapped.

    Returns
    -------
    (H, W) or (H, W, C) float32
    """
    h, w = img.shape[:2]
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0).astype(np.float32)
    fy = (y - y0).astype(np.float32)
    x0 = x0.astype(np.int64) % w
    y0 = y0.astype(np.int64) % h
    x1 = (x0 + 1) % w
    y1 = (y0 + 1) % h
    if img.ndim == 3:
        fx = fx[..., None]
        fy = fy[..., None]
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return (top * (1 - fy) + bot * fy).astype(np.float32)


def normalize(a: np.ndarray) -> np.ndarray:
    """Rescale an array to ``[0, 1]`` (float32)."""
    lo, hi = float(a.min()), float(a.max())
    return ((a - lo) / (hi - lo + 1e-8)).astype(np.float32)


def height_to_normal(height: np.ndarray, strength: float) -> np.ndarray:
    """Tangent-space normal map from a periodic height field (OpenGL / glTF, +Y up).

    Parameters
    ----------
    height : (S, S) float32
        Height in tile-relative units; slopes are taken per unit of ``u``/``v``, so the
        look does not depend on the map resolution.
    strength : float
        Multiplier on the slopes.

    Returns
    -------
    (S, S, 3) uint8
        ``(n + 1) / 2 * 255`` with ``n = normalize(-dh/dx, -dh/dy_up, 1)``.
    """
    s = height.shape[0]
    # Wrapped central differences keep the normal map tileable.
    dhdx = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) * (s / 2.0) * strength
    # Rows grow downwards but +Y (bitangent, increasing v in GL) points up the image.
    dhdy_up = (np.roll(height, 1, axis=0) - np.roll(height, -1, axis=0)) * (s / 2.0) * strength
    n = np.stack([-dhdx, -dhdy_up, np.ones_like(height)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return to_uint8((n + 1.0) * 0.5)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB (0-1) to linear (0-1), float32, any shape."""
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear (0-1) to sRGB (0-1), float32, any shape."""
    c = np.clip(np.asarray(c, np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


def to_uint8(a: np.ndarray) -> np.ndarray:
    """Float in ``[0, 1]`` to uint8 with rounding and clipping."""
    return np.clip(np.rint(np.asarray(a) * 255.0), 0, 255).astype(np.uint8)
