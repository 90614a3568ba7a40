"""Metal: brushed, polished, powder-coated, anodised, patinated, hammered, cast iron, galvanised."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import fbm, grid, smooth_noise, voronoi
from tmt.materials.spec import MaterialSpec
from tmt.materials.synth import Surface, mix, smoothstep


def synthesize(spec: MaterialSpec, size: int, rng: np.random.Generator) -> Surface:
    """Metal surface; powder coat and verdigris are dielectric (metalness 0) over the metal."""
    p = spec.params
    fam = spec.family
    u, _ = grid(size)
    base = np.asarray(p["color"], np.float32)
    rough0 = p["roughness"]
    smudge = fbm(rng, size, 3.0, octaves=4)
    albedo = np.broadcast_to(base, (size, size, 3)) * (1 + 0.02 * smudge)[..., None]
    rough = rough0 + 0.04 * smudge
    metal = np.ones_like(u)
    height = 0.002 * smudge
    if p["brush"] > 0:
        # Brushing: very long, fine streaks along u; roughness and slope vary across them.
        streak = smooth_noise(rng, size, size / 3, stretch=40.0) + 0.5 * smooth_noise(
            rng, size, size / 10, stretch=20.0
        )
        albedo = albedo * (1 + 0.05 * p["brush"] * streak)[..., None]
        rough = rough + 0.06 * p["brush"] * streak
        height = height + 0.004 * p["brush"] * streak
    elif fam == "anodised":  # bead-blasted satin
        height = height + 0.002 * smooth_noise(rng, size, size / 3)
    if fam == "powder_coated":
        metal = np.zeros_like(u)
        height = 0.0025 * fbm(rng, size, 24.0, octaves=3)  # orange peel
    elif fam == "hammered":
        f1, _, _ = voronoi(rng, size, p["dents"])
        height = height + 0.08 * f1**2 / p["dents"] * 10
        rough = rough + 0.05 * (1 - f1)
    elif fam == "cast_iron":
        grit = smooth_noise(rng, size, size / 4)
        pits = np.clip(grit - 1.2, 0, 1)
        albedo = albedo * (0.45 + 0.08 * smudge - 0.15 * pits)[..., None]
        height = 0.004 * fbm(rng, size, 40.0, octaves=3) - 0.004 * pits
        rough = rough + 0.1 * pits
    elif fam == "galvanised":
        _, _, cell = voronoi(rng, size, p["spangle"])
        table = rng.uniform(-1, 1, p["spangle"] ** 2).astype(np.float32)
        flake = table[cell]
        albedo = albedo * (1 + 0.08 * flake)[..., None]
        rough = rough + 0.12 * flake
        height = height + 0.001 * flake + 0.002 * smooth_noise(rng, size, size / 6, stretch=3.0)
    if fam == "patinated":
        n = fbm(rng, size, 3.0, octaves=5)
        thr = 1.0 - 2.0 * p["patina"]
        patina = smoothstep(thr, thr + 0.5, n)
        oxide = smoothstep(thr - 0.6, thr, n) * (1 - patina)  # darkened ring before the verdigris
        crust = fbm(rng, size, 30.0, octaves=3)
        pcol = np.asarray(p["patina_color"], np.float32) * (1 + 0.12 * crust)[..., None]
        albedo = albedo * (1 - 0.45 * oxide)[..., None]
        albedo = mix(albedo, pcol, patina)
        metal = 1 - patina
        rough = rough * (1 - patina) + (0.85 + 0.05 * crust) * patina
        height = height + 0.006 * patina * (1 + 0.3 * crust)
    return Surface(
        albedo=np.clip(albedo, 0, 1),
        roughness=np.clip(rough, 0.03, 1),
        metalness=np.clip(metal, 0, 1),
        height=height.astype(np.float32),
        bump=p["bump"] * 200,
    )
