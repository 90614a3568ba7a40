"""Light rigs: a few plausible set-ups (studio, window, overhead, warm interior, daylight).

pyrender has no image-based lighting, so each rig is a small set of analytic lights plus
ambient. Directions are given relative to the camera so that a rig looks the same from
any view, as a photographer would place it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmt.render.camera import look_at

RIGS = ("studio", "window", "overhead", "warm_interior", "daylight")


@dataclass(frozen=True)
class Light:
    kind: str  # "directional" | "point"
    color: tuple[float, float, float]
    intensity: float
    # Direction the light comes FROM, in camera coordinates (x right, y up, z towards viewer).
    direction: tuple[float, float, float]
    distance: float = 0.0  # for point lights: metres from the target


@dataclass(frozen=True)
class LightRig:
    name: str
    ambient: float
    lights: tuple[Light, ...]

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "ambient": round(self.ambient, 4),
            "lights": [
                {
                    "kind": lt.kind,
                    "color": [round(c, 4) for c in lt.color],
                    "intensity": round(lt.intensity, 4),
                    "direction": [round(c, 4) for c in lt.direction],
                    "distance": round(lt.distance, 4),
                }
                for lt in self.lights
            ],
        }


def _unit(v: np.ndarray) -> tuple[float, float, float]:
    v = v / np.linalg.norm(v)
    return (float(v[0]), float(v[1]), float(v[2]))


def _tint(rng: np.random.Generator, warmth: float) -> tuple[float, float, float]:
    """A light colour: warmth > 0 is warmer (tungsten), < 0 cooler (overcast sky)."""
    w = warmth + rng.normal(0, 0.03)
    return (float(np.clip(1.0 + 0.25 * w, 0, 1)), float(np.clip(1.0 + 0.02 * w, 0, 1)), float(np.clip(1.0 - 0.35 * w, 0, 1)))


def sample_rig(rng: np.random.Generator, name: str | None = None) -> LightRig:
    """A light rig, by name or drawn at random, with jittered directions and intensities."""
    name = name or str(rng.choice(RIGS))
    jitter = lambda s=0.25: rng.normal(0, s, size=3)
    if name == "studio":  # key, fill and rim
        lights = (
            Light("directional", _tint(rng, 0.0), rng.uniform(2.5, 3.5), _unit(np.array([0.8, 0.7, 0.9]) + jitter())),
            Light("directional", _tint(rng, 0.0), rng.uniform(0.8, 1.4), _unit(np.array([-1.0, 0.3, 0.8]) + jitter())),
            Light("directional", _tint(rng, 0.0), rng.uniform(1.0, 2.0), _unit(np.array([0.0, 0.8, -1.0]) + jitter())),
        )
        ambient = rng.uniform(0.25, 0.4)
    elif name == "window":  # one strong side light, weak bounce
        side = rng.choice([-1.0, 1.0])
        lights = (
            Light("directional", _tint(rng, -0.3), rng.uniform(3.5, 5.0), _unit(np.array([side, 0.4, 0.3]) + jitter())),
            Light("directional", _tint(rng, 0.1), rng.uniform(0.4, 0.8), _unit(np.array([-side, 0.1, 0.7]) + jitter())),
        )
        ambient = rng.uniform(0.15, 0.3)
    elif name == "overhead":  # softbox above: several point lights on a ring
        n = int(rng.integers(3, 6))
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, np.pi)
        lights = tuple(
            Light("point", _tint(rng, 0.0), rng.uniform(6.0, 10.0), _unit(np.array([np.cos(a) * 0.6, 1.0, np.sin(a) * 0.6])), 2.5)
            for a in angles
        )
        ambient = rng.uniform(0.25, 0.4)
    elif name == "warm_interior":  # tungsten lamps at head height
        lights = (
            Light("point", _tint(rng, 1.0), rng.uniform(10.0, 16.0), _unit(np.array([0.9, 0.5, 0.8]) + jitter()), 2.2),
            Light("point", _tint(rng, 0.8), rng.uniform(5.0, 9.0), _unit(np.array([-0.9, 0.6, 0.5]) + jitter()), 2.5),
        )
        ambient = rng.uniform(0.2, 0.35)
    elif name == "daylight":  # sun and sky
        lights = (
            Light("directional", _tint(rng, 0.2), rng.uniform(3.0, 4.5), _unit(np.array([rng.uniform(-1, 1), 1.2, 0.6]) + jitter())),
            Light("directional", _tint(rng, -0.6), rng.uniform(1.0, 1.6), _unit(np.array([0.0, 1.0, 0.2]) + jitter(0.1))),
        )
        ambient = rng.uniform(0.35, 0.5)
    else:
        raise ValueError(f"unknown light rig {name!r}; expected one of {', '.join(RIGS)}")
    return LightRig(name, float(ambient), lights)


def light_pose(light: Light, camera_pose: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(4, 4) world pose of ``light`` for a camera at ``camera_pose`` looking at ``target``."""
    direction_world = camera_pose[:3, :3] @ np.asarray(light.direction)
    reach = light.distance if light.kind == "point" else 3.0
    return look_at(target + reach * direction_world, target)
