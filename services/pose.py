"""Camera pose of the photo (paper section 3, after DISN), and the camera that frames the shape."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.models import OnnxModel
from services.preprocess import framed, normalise
from tmt.render.camera import Camera, framing_distance
from tmt.vision.pose_angles import decode


@dataclass
class PoseEstimate:
    azimuth_deg: float
    elevation_deg: float
    fov_deg: float
    confidence: float
    mirror_probability: float

    def camera_for(self, bounds: np.ndarray) -> Camera:
        """A camera at this pose framing an object with ``bounds`` (2, 3); the crops make distance moot."""
        radius = float(np.linalg.norm(bounds[1] - bounds[0]) / 2.0)
        fov = float(np.clip(self.fov_deg, 20.0, 70.0))
        centre = tuple(float(v) for v in bounds.mean(axis=0))
        return Camera(self.azimuth_deg, float(np.clip(self.elevation_deg, -10.0, 80.0)), framing_distance(radius, fov), fov, centre)


def estimate_pose(model: OnnxModel, rgb: np.ndarray, mask: np.ndarray) -> PoseEstimate:
    """rgb : (h, w, 3) uint8 photo over white, mask : (h, w) bool object mask."""
    crop, _ = framed(rgb, mask, model.sidecar)
    outputs = model.run(image=normalise(crop, model.sidecar)[None])
    azimuth = model.sidecar["azimuth"]
    decoded = decode(outputs, bins=int(azimuth["bins"]), mode=azimuth.get("decode_mode", "hybrid"))
    return PoseEstimate(
        azimuth_deg=round(float(decoded["azimuth_deg"][0]), 3),
        elevation_deg=round(float(decoded["elevation_deg"][0]), 3),
        fov_deg=round(float(decoded["fov_deg"][0]), 3),
        confidence=float(decoded["confidence"][0]),
        mirror_probability=float(decoded["mirror_probability"][0]),
    )
