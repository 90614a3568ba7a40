"""Leather: cellular grain at two scales, creases, pores, mottling; suede nap; patent gloss."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import fbm, grid, smooth_noise, voronoi
from tmt.materials.spec import MaterialSpec
from tmt.materials.synth import Surface, smoothstep


def synthesize(spec: MaterialSpec, size: int, rng: np.random.Generator) -> Surface:
    """Leather surface: grain cells are periodic Voronoi cells, creases are ridged periodic noise."""
    p = spec.params
    u, _ = grid(size)
    f1, f2, _ = voronoi(rng, size, p["cells"])
    g1, g2, _ = voronoi(rng, size, int(p["cells"] * 2.3))
    # Cells are domed plateaus; the furrows between them sit where f2 - f1 is small.
    cells = np.sqrt(smoothstep(0.0, 0.35, f2 - f1)) + 0.4 * np.sqrt(smoothstep(0.0, 0.3, g2 - g1))
    ridge = np.clip(
        1 - np.abs(fbm(rng, size, 3.0, octaves=4, stretch=2.5, angle=float(rng.uniform(0, np.pi)))), 0, 1
    )
    creases = ridge**10 * p["creases"]
    pores = np.clip(smooth_noise(rng, size, size / 4) - 2.0, 0, 1)
    mottle = fbm(rng, size, 4.0, octaves=4)
    if spec.family == "suede":
        nap = fbm(rng, size, size / 8, octaves=2)
        height = 0.3 * nap
        tone = 1 + 0.06 * nap + p["mottle"] * 0.5 * mottle
    else:
        height = p["grain_depth"] * cells / 1.4 - 0.8 * creases - 0.3 * pores
        tone = 0.78 + 0.22 * p["grain_depth"] ** 0.5 * cells / 1.4 - 0.35 * creases + p["mottle"] * mottle
    albedo = np.asarray(p["color"], np.float32) * tone[..., None]
    # Furrows hold less finish, so they are rougher than the polished tops.
    rough = p["roughness"] + 0.12 * (1 - cells / 1.4) * p["grain_depth"] + 0.1 * creases
    return Surface(
        albedo=np.clip(albedo, 0, 1),
        roughness=np.clip(rough, 0.04, 1),
        metalness=np.zeros_like(u),
        height=(height / p["cells"]).astype(np.float32),
        bump=p["bump"] * 60,
    )
