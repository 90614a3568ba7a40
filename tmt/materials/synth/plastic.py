"""Plastic: matte, glossy, stippled (textured) and speckled (recycled) moulded surfaces."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import fbm, grid, smooth_noise, voronoi
from tmt.materials.spec import MaterialSpec
from tmt.materials.synth import Surface, mix, smoothstep


def synthesize(spec: MaterialSpec, size: int, rng: np.random.Generator) -> Surface:
    """Plastic surface: near-uniform colour; relief only for stipple, flecks only for speckled."""
    p = spec.params
    u, _ = grid(size)
    var = fbm(rng, size, 2.0, octaves=3)
    albedo = (
        np.broadcast_to(np.asarray(p["color"], np.float32), (size, size, 3)) * (1 + 0.015 * var)[..., None]
    )
    rough = p["roughness"] + 0.02 * var
    height = 0.001 * var
    if p["stipple"]:
        f1, _, _ = voronoi(rng, size, p["stipple"])
        bumps = np.clip(1 - f1, 0, 1) ** 2 + 0.3 * smooth_noise(rng, size, p["stipple"] * 2.0)
        height = bumps / p["stipple"]
        rough = rough - 0.08 * (bumps - 0.3)  # tool-polished peaks
    if p["flecks"]:
        fl = smoothstep(1.6, 2.0, smooth_noise(rng, size, size / 6) + 3.0 * p["flecks"])
        albedo = mix(albedo, p["fleck_color"], fl)
    return Surface(
        albedo=np.clip(albedo, 0, 1),
        roughness=np.clip(rough, 0.04, 1),
        metalness=np.zeros_like(u),
        height=height.astype(np.float32),
        bump=p["bump"] * 60,
    )
