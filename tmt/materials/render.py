"""Materials as pyrender materials (for the project's renderers and the standard scene).

pyrender ignores texture transforms, so callers scale UVs by ``1 / spec.tile_size_m``
(UVs in metres) themselves. pyrender's shader reads metalness/roughness from the
texture's first two channels, so the glTF G/B channels are handed over as ``"GB"``.
Sheen and clearcoat have no pyrender counterpart and are not represented here.
"""

from __future__ import annotations

import numpy as np

import tmt.render.gl  # noqa: F401  (EGL platform and np.infty, before pyrender)
from tmt.materials.noise import srgb_to_linear
from tmt.materials.spec import MaterialMaps, MaterialSpec
from tmt.materials.tint import Tint, tinted_base_color
from tmt.render.gl import pyrender

__all__ = ["tinted_material", "to_pyrender_material"]

_GLTF = pyrender.constants.GLTF


def _texture(source, channels: str) -> pyrender.Texture:
    # Repeat wrapping: the maps are tileable and UVs run over many tiles.
    sampler = pyrender.Sampler(
        wrapS=_GLTF.REPEAT,
        wrapT=_GLTF.REPEAT,
        magFilter=_GLTF.LINEAR,
        minFilter=_GLTF.LINEAR_MIPMAP_LINEAR,
    )
    return pyrender.Texture(source=source, source_channels=channels, sampler=sampler)


def to_pyrender_material(
    spec: MaterialSpec, maps: MaterialMaps, tint: Tint | None = None
) -> pyrender.MetallicRoughnessMaterial:
    """Build a textured metallic-roughness material; all factors are 1 so the maps rule.

    Parameters
    ----------
    spec : MaterialSpec
    maps : MaterialMaps
        ``(S, S, 3) uint8`` base colour (sRGB), metallic-roughness (glTF G/B) and normal maps.
    tint : linear-RGB gain on the base colour (``tmt.materials.tint``), or None.

    Returns
    -------
    pyrender.MetallicRoughnessMaterial
    """
    return pyrender.MetallicRoughnessMaterial(
        name=spec.name,
        baseColorFactor=[1.0, 1.0, 1.0, 1.0],
        metallicFactor=1.0,
        roughnessFactor=1.0,
        baseColorTexture=_texture(tinted_base_color(maps.base_color, tint), "RGB"),
        metallicRoughnessTexture=_texture(maps.metallic_roughness, "GB"),
        normalTexture=_texture(maps.normal, "RGB"),
    )


def tinted_material(
    plain: pyrender.MetallicRoughnessMaterial, maps: MaterialMaps, tint: Tint
) -> pyrender.MetallicRoughnessMaterial:
    """``plain`` with its base colour tinted; its metallic-roughness and normal textures are the same
    objects, so a renderer that has them in its GL context does not upload them again.

    The shader multiplies the linear base colour by ``baseColorFactor``, which is the tint itself wherever no
    texel would pass white under it: then the plain texture is shared too and nothing is uploaded (a tinted map
    was 30-40 ms of a job's texture uploads). A tint that would clip gets its own map, as the GLB does.
    """
    gain = np.asarray(tint, np.float64)
    if (gain * srgb_to_linear(maps.base_color.reshape(-1, 3).max(axis=0) / 255.0)).max() <= 1.0:
        base_factor, base_texture = [*map(float, gain), 1.0], plain.baseColorTexture
    else:
        base_factor, base_texture = [1.0, 1.0, 1.0, 1.0], _texture(tinted_base_color(maps.base_color, tint), "RGB")
    return pyrender.MetallicRoughnessMaterial(
        name=plain.name,
        baseColorFactor=base_factor,
        metallicFactor=1.0,
        roughnessFactor=1.0,
        baseColorTexture=base_texture,
        metallicRoughnessTexture=plain.metallicRoughnessTexture,
        normalTexture=plain.normalTexture,
    )
