"""Wood: growth rings (cathedral or straight), pores, medullary rays, knots, veneer strips, paint."""

from __future__ import annotations

import numpy as np

from tmt.materials.noise import fbm, grid, smooth_noise
from tmt.materials.spec import MaterialSpec
from tmt.materials.synth import Surface, mix, smoothstep


def synthesize(spec: MaterialSpec, size: int, rng: np.random.Generator) -> Surface:
    """Wood surface; the grain runs along ``u`` (columns), rings are stacked along ``v``.

    Rings are the fractional part of a phase ``rings * v + warp``: ``rings`` is an integer
    and the warp is periodic noise, so the pattern wraps exactly.
    """
    p = spec.params
    fam = spec.family
    u, v = grid(size)
    rings = p["rings"] * (2 if fam == "quartersawn" else 1)
    # Long, gentle waves along the grain: flat-sawn boards show cathedral arches.
    wave = fbm(rng, size, 1.5, octaves=3, stretch=4.0)
    amp = {"flatsawn": 2.5, "knotty": 1.8, "veneer": 1.2}.get(fam, 0.4) * p["warp"] * 2
    phase = rings * v + amp * wave
    if p["strips"] > 1:
        # Veneer leaves side by side; boundaries sit off v=0 so the wrap falls mid-leaf.
        k = p["strips"]
        idx = np.floor(v * k + 0.5).astype(np.int32) % k
        leaf = (v * k + 0.5) % 1.0  # position across the leaf, 0..1
        if k % 2 == 0:
            leaf = np.where(idx % 2 == 1, 1.0 - leaf, leaf)  # book-matched: every other leaf mirrored
        phase = rings / k * leaf + rng.uniform(0, 1, k).astype(np.float32)[idx] + amp * wave
    phase += 0.15 * fbm(rng, size, 6.0, octaves=3, stretch=3.0)
    knot_mask = np.zeros_like(u)
    for _ in range(p["knots"]):  # at most 3 knots, each a whole-array pass
        cu, cv = rng.uniform(0, 1, 2)
        du = (u - cu + 0.5) % 1.0 - 0.5  # wrapped offsets keep knots tileable
        dv = (v - cv + 0.5) % 1.0 - 0.5
        r_k = float(rng.uniform(0.03, 0.06))
        r = np.sqrt((du / 1.6) ** 2 + dv**2) / r_k
        phase += 2.0 * np.exp(-((r / 2.5) ** 2))  # rings swell around the knot
        knot_mask = np.maximum(knot_mask, smoothstep(1.1, 0.7, r))
        phase = np.where(r < 1.0, r * 4.0, phase)
    t = phase % 1.0
    late = t ** p["ring_sharpness"]  # slow earlywood-to-latewood ramp, abrupt ring boundary
    tone = 0.75 * late + 0.12 * fbm(rng, size, 3.0, octaves=3, stretch=3.0)
    albedo = mix(p["light"], p["dark"], np.clip(tone + 0.2, 0, 1))
    # Pores: fine dark streaks along the grain, concentrated in earlywood (ring-porous species).
    pore_noise = smooth_noise(rng, size, size / 5, stretch=10.0)
    pores = np.clip(pore_noise - 1.3, 0, 1) * p["pores"] * (1.2 - late)
    albedo *= (1 - 0.55 * pores)[..., None]
    height = -0.25 * late - 0.6 * pores
    rough = p["roughness"] + p["roughness_var"] * (pores * 2 + 0.3 * smooth_noise(rng, size, 8))
    if p["rays"] > 0:
        rays = smoothstep(0.9, 1.6, smooth_noise(rng, size, 14, stretch=5.0, angle=0.15)) * p["rays"]
        albedo = mix(albedo, np.asarray(p["light"]) * 1.08, rays * 0.6)
        rough = rough - 0.1 * rays
    albedo = mix(albedo, np.asarray(p["dark"]) * 0.6, knot_mask * 0.8)
    if p["paint"] is not None:
        paint = np.asarray(p["paint"], np.float32)
        shade = 1.0 + 0.04 * fbm(rng, size, 4.0, octaves=3) - 0.05 * late
        albedo = paint * shade[..., None]
        height = 0.5 * height
    if p["finish"] == "lacquered":
        rough = p["roughness"] + 0.3 * (rough - p["roughness"])
    return Surface(
        albedo=np.clip(albedo, 0, 1),
        roughness=np.clip(rough, 0.05, 1),
        metalness=np.zeros_like(u),
        height=height.astype(np.float32),
        bump=p["bump"],
    )
