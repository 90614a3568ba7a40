"""Cameras on a sphere around the object, and their sampling for training renders.

Convention (metres, glTF Y-up, the object's front faces +Z): azimuth 0 looks at the
front, positive azimuth moves the camera towards +X (the object's left side as seen
from the front), elevation is above the horizon. A left-right mirror of the pose is
``azimuth -> -azimuth``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    azimuth_deg: float
    elevation_deg: float
    distance: float
    fov_deg: float  # vertical field of view
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def position(self) -> np.ndarray:
        """(3,) float64 camera centre in world coordinates."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        offset = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        return np.asarray(self.target, dtype=np.float64) + self.distance * offset

    def pose(self) -> np.ndarray:
        """(4, 4) float64 camera-to-world matrix (OpenGL: the camera looks down its -Z)."""
        return look_at(self.position(), np.asarray(self.target, dtype=np.float64))

    def mirrored(self) -> Camera:
        return Camera(-self.azimuth_deg, self.elevation_deg, self.distance, self.fov_deg, self.target)

    def to_json(self) -> dict:
        data = asdict(self)
        data["target"] = [round(float(v), 6) for v in self.target]
        return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in data.items()}

    @classmethod
    def from_json(cls, data: dict) -> Camera:
        return cls(
            float(data["azimuth_deg"]),
            float(data["elevation_deg"]),
            float(data["distance"]),
            float(data["fov_deg"]),
            tuple(float(v) for v in data.get("target", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
        )


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) camera-to-world pose at ``eye`` looking at ``target``."""
    up = np.array([0.0, 1.0, 0.0]) if up is None else up
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-8:  # looking straight down: any right vector will do
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, true_up, back, eye
    return pose


def framing_distance(radius: float, fov_deg: float, fill: float = 1.0) -> float:
    """Distance at which a bounding sphere of ``radius`` fills ``fill`` of the view height."""
    return radius / math.sin(math.radians(fov_deg) / 2.0) / fill


def sample_camera(rng: np.random.Generator, bounds: np.ndarray) -> Camera:
    """A photo-like camera for an object with ``bounds`` (2, 3): mostly frontal, slightly above.

    Product photos show furniture from the front three-quarters far more often than from
    behind, so azimuth is drawn from [-110, 110] degrees with more mass near the front.
    """
    centre = bounds.mean(axis=0)
    radius = float(np.linalg.norm(bounds[1] - bounds[0]) / 2.0)
    azimuth = float(np.clip(rng.normal(0.0, 50.0), -110.0, 110.0))
    elevation = float(rng.uniform(2.0, 35.0))
    fov = float(rng.uniform(30.0, 55.0))
    distance = framing_distance(radius, fov, fill=float(rng.uniform(0.8, 1.0)))
    return Camera(round(azimuth, 4), round(elevation, 4), round(distance, 4), round(fov, 4), tuple(map(float, centre)))
