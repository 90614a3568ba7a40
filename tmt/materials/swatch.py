"""A small lit sphere of one material, shaded on the CPU (numpy only: no OpenGL, so the API can make it).

The sphere is ``SPHERE_DIAMETER_M`` across, so the maps tile at their physical size as on a part. Shading:
metallic-roughness GGX (Cook-Torrance, Schlick Fresnel, Smith visibility) with a Lambert base under one
key and one fill light, plus a sky/ground environment for the ambient and the reflections (blurred towards
its mean with roughness); the normal map perturbs the normal; ``clearcoat`` adds a second, dielectric lobe
and ``sheen`` a rim of the sheen colour. It is a preview of the maps, not the renderer of the previews
(pyrender, :mod:`tmt.render`), so the two differ in lighting but not in the material.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from tmt.materials.spec import MaterialMaps, MaterialSpec

__all__ = ["SPHERE_DIAMETER_M", "render_swatch", "swatch_png"]

SPHERE_DIAMETER_M = 0.3
SUPERSAMPLE = 2  # rendered at twice the size, then averaged: smooth edges and less texture aliasing
# (direction towards the light, linear RGB radiance): a warm key from the upper left, a cool fill
_LIGHTS = (
    ((-0.55, 0.6, 0.58), (2.6, 2.5, 2.35)),
    ((0.7, 0.1, 0.7), (0.55, 0.6, 0.7)),
)
_SKY = np.array([0.55, 0.6, 0.7], np.float32)
_GROUND = np.array([0.22, 0.2, 0.18], np.float32)


def _linear(srgb: np.ndarray) -> np.ndarray:
    c = srgb.astype(np.float32) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb(linear: np.ndarray) -> np.ndarray:
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.clip(np.sum(a * b, axis=-1, keepdims=True), 0.0, 1.0)


def _ggx(n_h: np.ndarray, n_l: np.ndarray, n_v: np.ndarray, roughness: np.ndarray) -> np.ndarray:
    """GGX distribution times the height-correlated Smith visibility term."""
    a2 = np.maximum(roughness**2, 2e-3) ** 2
    d = a2 / (np.pi * (n_h**2 * (a2 - 1.0) + 1.0) ** 2)
    vis = 0.5 / np.maximum(
        n_l * np.sqrt(n_v**2 * (1 - a2) + a2) + n_v * np.sqrt(n_l**2 * (1 - a2) + a2), 1e-6
    )
    return d * vis


def _environment(direction: np.ndarray, blur: np.ndarray) -> np.ndarray:
    """Sky above, ground below, a soft horizon; ``blur`` (0..1) goes towards the mean."""
    t = np.clip(0.5 + 0.5 * direction[..., 1:2] / 0.35, 0.0, 1.0)
    sharp = _GROUND + (_SKY - _GROUND) * t
    return sharp + (0.5 * (_SKY + _GROUND) - sharp) * blur


def _prefiltered(maps: MaterialMaps, texels_per_pixel: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The maps box-filtered down to about one texel per pixel at the sphere's centre (a mip level), so
    fine weaves do not alias into moiré; the maps are tileable and a power-of-two halving keeps them so."""
    level = int(np.clip(np.floor(np.log2(max(texels_per_pixel, 1.0))), 0, 6))
    side = max(maps.base_color.shape[0] >> level, 1)
    if side == maps.base_color.shape[0]:
        return maps.base_color, maps.metallic_roughness, maps.normal
    return tuple(  # type: ignore[return-value]
        np.asarray(Image.fromarray(a).resize((side, side), Image.Resampling.BOX))
        for a in (maps.base_color, maps.metallic_roughness, maps.normal)
    )


def render_swatch(spec: MaterialSpec, maps: MaterialMaps, size: int = 96) -> np.ndarray:
    """The material on a sphere, seen from the front, over transparency.

    Parameters
    ----------
    spec : MaterialSpec (``tile_size_m``, ``sheen``, ``clearcoat``)
    maps : MaterialMaps, (S, S, 3) uint8 each
    size : side of the image in pixels

    Returns
    -------
    (size, size, 4) uint8 sRGB with straight alpha (the sphere's coverage)
    """
    s = size * SUPERSAMPLE
    x, y = np.meshgrid((np.arange(s) + 0.5) / s * 2 - 1, 1 - (np.arange(s) + 0.5) / s * 2)  # (s, s) each
    r2 = x**2 + y**2
    inside = r2 < 1.0
    z = np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))
    n = np.stack([x, y, z], axis=-1).astype(np.float32)  # (s, s, 3) the sphere's normal, view space

    # Texture coordinates in metres along the surface (longitude, colatitude), then in tiles.
    radius = SPHERE_DIAMETER_M / 2
    lon = np.arctan2(x, z)
    colat = np.arccos(np.clip(y, -1.0, 1.0))
    tiles = radius / float(spec.tile_size_m)
    base_map, mr_map, normal_map = _prefiltered(
        maps, texels_per_pixel=2.0 / s * tiles * maps.base_color.shape[0]
    )
    m = base_map.shape[0]
    col = np.floor(lon * tiles * m).astype(np.int64) % m
    row = np.floor(colat * tiles * m).astype(np.int64) % m
    base = _linear(base_map[row, col])  # (s, s, 3)
    mr = mr_map[row, col].astype(np.float32) / 255.0
    roughness, metal = mr[..., 1:2], mr[..., 2:3]
    tn = normal_map[row, col].astype(np.float32) / 127.5 - 1.0  # tangent space, +Y up

    tangent = _unit(np.stack([np.cos(lon), np.zeros_like(lon), -np.sin(lon)], axis=-1).astype(np.float32))
    bitangent = np.cross(n, tangent)  # towards the north pole: "up" in the map
    shading_n = _unit(tangent * tn[..., :1] + bitangent * tn[..., 1:2] + n * tn[..., 2:3])

    view = np.array([0.0, 0.0, 1.0], np.float32)
    n_v = np.maximum(_dot(shading_n, view), 1e-4)
    f0 = 0.04 + (base - 0.04) * metal
    diffuse_colour = base * (1.0 - metal)
    fresnel_v = f0 + (1.0 - f0) * (1.0 - n_v) ** 5
    clearcoat = spec.clearcoat or {}
    coat = float(clearcoat.get("factor", 0.0))
    coat_rough = np.float32(clearcoat.get("roughness", 0.1))
    coat_fresnel = coat * (0.04 + 0.96 * (1.0 - _dot(n, view)) ** 5)  # the coat is smooth: geometric normal

    out = diffuse_colour * _environment(shading_n, np.ones_like(n_v)) * 0.9  # ambient: the environment's mean
    reflected = _unit(2.0 * n_v * shading_n - view)
    out += fresnel_v * _environment(reflected, roughness)
    for towards, radiance in _LIGHTS:
        light = _unit(np.array(towards, np.float32))
        half = _unit(light + view)
        n_l = _dot(shading_n, light)
        n_h = _dot(shading_n, half)
        fresnel = f0 + (1.0 - f0) * (1.0 - _dot(half, view)) ** 5
        lobe = diffuse_colour / np.pi * (1.0 - fresnel) + fresnel * _ggx(n_h, n_l, n_v, roughness)
        if coat:
            g_l = _dot(n, light)
            coat_lobe = _ggx(_dot(n, half), g_l, np.maximum(_dot(n, view), 1e-4), coat_rough)
            lobe = lobe * (1.0 - coat_fresnel) + coat_fresnel * coat_lobe * (g_l > 0) / np.maximum(n_l, 1e-4)
        out += lobe * n_l * np.asarray(radiance, np.float32)
    if spec.sheen:
        rim = (1.0 - n_v) ** 3
        out += np.asarray(spec.sheen["color"], np.float32) * rim * 0.6

    rgb = out / (1.0 + out)  # Reinhard: highlights roll off instead of clipping
    rgba = np.concatenate([_srgb(rgb * 1.6), inside[..., None].astype(np.float32)], axis=-1)
    rgba[~inside, :3] = 0.0
    # Average each SUPERSAMPLE x SUPERSAMPLE block, colour weighted by coverage (straight alpha out).
    blocks = rgba.reshape(size, SUPERSAMPLE, size, SUPERSAMPLE, 4).mean(axis=(1, 3))
    alpha = blocks[..., 3:4]
    colour = np.where(alpha > 0, blocks[..., :3] / np.maximum(alpha, 1e-6), 0.0)
    return (np.concatenate([colour, alpha], axis=-1) * 255.0 + 0.5).clip(0, 255).astype(np.uint8)


def swatch_png(spec: MaterialSpec, maps: MaterialMaps, size: int = 96) -> bytes:
    """:func:`render_swatch` as PNG bytes."""
    buf = io.BytesIO()
    Image.fromarray(render_swatch(spec, maps, size), "RGBA").save(buf, format="PNG", optimize=True)
    return buf.getvalue()
