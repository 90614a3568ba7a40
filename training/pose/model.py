"""Camera pose network: an object-centred crop in, azimuth / elevation / field of view out.

After DISN's camera network (the paper's supplement, "Camera pose estimation"): a convolutional
feature extractor with global pooling, then fully connected regression heads. Where this departs
from it, and why:

* A small residual network instead of VGG16 (no ImageNet weights can be downloaded here, and the
  cpu preset must train in minutes on two cores).
* The paper regresses a 6D rotation and a translation supervised through a point cloud. Our training
  cameras all look at the object's centre from a sphere (``tmt.render.camera``), with no roll, so the
  pose is exactly (azimuth, elevation, distance, fov). Azimuth is regressed as (sin, cos) plus a
  classification over azimuth bins: the bins make the left-right mirror confusion (azimuth vs
  -azimuth, the paper's failure case) visible as a second mode, and give the regression a coarse
  answer to refine. Elevation and fov are regressed in degrees.
* The crop (``tmt.vision.crop``) normalises the object's image position and size, so distance is not
  observable from it; fov is, weakly, through perspective, so fov is the secondary output and the
  renderer frames the shape with ``framing_distance`` for it.

:func:`decode` turns the raw outputs (torch or onnxruntime, as numpy) into degrees.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

OUTPUT_NAMES = ("azimuth_logits", "azimuth_sincos", "elevation_deg", "fov_deg")


@dataclass(frozen=True)
class PoseNetConfig:
    input_size: int = 128
    widths: tuple[int, ...] = (32, 64, 128, 256)  # one residual stage per width, strides 2 after the first
    blocks: tuple[int, ...] = (1, 1, 1, 1)  # residual blocks per stage
    stem_stride: int = 4  # 2: a stride-2 conv; 4: followed by a stride-2 max pool (ResNet's stem)
    hidden: int = 256  # fully connected layer shared by the heads
    dropout: float = 0.0
    azimuth_bins: int = 24  # 15 degree bins over the full circle, bin 0 centred at -180 + 7.5
    # Regression outputs are a centre plus a scale times the raw output, so the heads start near
    # the training distribution (tmt.render.camera.sample_camera: elevation 2-35, fov 30-55).
    elevation_centre: float = 18.5
    elevation_scale: float = 10.0
    fov_centre: float = 42.5
    fov_scale: float = 7.5

    def __post_init__(self) -> None:
        if len(self.widths) != len(self.blocks):
            raise ValueError(f"widths {self.widths} and blocks {self.blocks} differ in length")
        if self.azimuth_bins < 2:
            raise ValueError("azimuth_bins must be at least 2")

    @property
    def bin_width_deg(self) -> float:
        return 360.0 / self.azimuth_bins

    def bin_centres_deg(self) -> np.ndarray:
        """(azimuth_bins,) float64 bin centres in (-180, 180)."""
        return -180.0 + self.bin_width_deg * (np.arange(self.azimuth_bins) + 0.5)

    @classmethod
    def preset(cls, name: str, **overrides) -> PoseNetConfig:
        """``smoke``: tests; ``cpu``: minutes on two cores; ``gpu``: 224 px, two blocks per stage, wider."""
        presets: dict[str, dict] = {
            "smoke": {"input_size": 64, "widths": (8, 16, 32), "blocks": (1, 1, 1), "hidden": 32},
            "cpu": {},
            "gpu": {
                "input_size": 224,
                "widths": (64, 128, 256, 512),
                "blocks": (2, 2, 2, 2),
                "hidden": 512,
                "dropout": 0.1,
            },
        }
        if name not in presets:
            raise ValueError(f"unknown preset {name!r}; choose from {sorted(presets)}")
        return cls(**{**presets[name], **overrides})

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, data: dict) -> PoseNetConfig:
        names = {f.name for f in fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in names})


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 convs with batch norm, a projected shortcut when the shape changes."""

    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + self.shortcut(x))


class PoseNet(nn.Module):
    """(B, 3, S, S) normalised RGB -> azimuth bin logits (B, K), unit (sin, cos) (B, 2), elevation (B,), fov (B,)."""

    def __init__(self, config: PoseNetConfig) -> None:
        super().__init__()
        self.config = config
        w0 = config.widths[0]
        if config.stem_stride not in (2, 4):
            raise ValueError(f"stem_stride must be 2 or 4, got {config.stem_stride}")
        stem: list[nn.Module] = [
            nn.Conv2d(3, w0, 3, 2, 1, bias=False),
            nn.BatchNorm2d(w0),
            nn.ReLU(inplace=True),
        ]
        if config.stem_stride == 4:  # ResNet's stem pooling: a quarter of the work in the first stage
            stem.append(nn.MaxPool2d(3, 2, 1))
        self.stem = nn.Sequential(*stem)
        layers: list[nn.Module] = []
        c_in = w0
        for i, (width, n) in enumerate(zip(config.widths, config.blocks)):
            for j in range(n):
                layers.append(BasicBlock(c_in, width, stride=2 if (i > 0 and j == 0) else 1))
                c_in = width
        self.stages = nn.Sequential(*layers)
        self.num_features = c_in
        self.fc = nn.Sequential(
            nn.Linear(c_in, config.hidden), nn.ReLU(inplace=True), nn.Dropout(config.dropout)
        )
        self.azimuth_logits = nn.Linear(config.hidden, config.azimuth_bins)
        self.azimuth_sincos = nn.Linear(config.hidden, 2)
        self.elevation = nn.Linear(config.hidden, 1)
        self.fov = nn.Linear(config.hidden, 1)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        for m in self.modules():  # zero-init the last norm of each block: blocks start as identities
            if isinstance(m, BasicBlock):
                nn.init.zeros_(m.bn2.weight)

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) -> (B, num_features) globally pooled features."""
        x = self.stages(self.stem(x))  # (B, C, S/32, S/32) at the default strides
        return x.mean(dim=(2, 3))

    def forward_head(
        self, features: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        c = self.config
        h = self.fc(features)
        sincos = F.normalize(self.azimuth_sincos(h), dim=1, eps=1e-6)
        elevation = c.elevation_centre + c.elevation_scale * self.elevation(h).squeeze(1)
        fov = c.fov_centre + c.fov_scale * self.fov(h).squeeze(1)
        return self.azimuth_logits(h), sincos, elevation, fov

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.forward_head(self.forward_features(x))


# --------------------------------------------------------------------------- angles and decoding


def wrap_deg(angle):
    """Wrap degrees to [-180, 180); numpy arrays or scalars."""
    return (np.asarray(angle, dtype=np.float64) + 180.0) % 360.0 - 180.0


def angle_error_deg(a, b) -> np.ndarray:
    """Absolute wrapped difference in [0, 180]."""
    return np.abs(wrap_deg(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)))


def azimuth_bin(azimuth_deg, bins: int) -> np.ndarray:
    """Bin index of each azimuth; bin k covers [-180 + k w, -180 + (k + 1) w)."""
    width = 360.0 / bins
    return (np.floor((wrap_deg(azimuth_deg) + 180.0) / width).astype(np.int64)) % bins


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


DECODE_MODES = ("hybrid", "sincos", "bins")


def decode(
    outputs, config: PoseNetConfig | None = None, *, mode: str = "hybrid", bins: int | None = None
) -> dict:
    """Raw outputs (a tuple in :data:`OUTPUT_NAMES` order, or a dict by name; numpy or torch) -> degrees.

    Modes for the azimuth:

    * ``sincos``: ``atan2`` of the regressed (sin, cos).
    * ``bins``: circular mean of the bin probabilities over the top bin and its two neighbours.
    * ``hybrid`` (default): the bins pick the mode, the (sin, cos) refines it; when the regression
      lies more than 1.5 bin widths from the bins' answer (typically the mirror of it, or a
      compromise between two modes), the bins' answer is kept.

    Returns a dict of (B,) float64 arrays: ``azimuth_deg`` in [-180, 180), ``elevation_deg``,
    ``fov_deg``, ``azimuth_sincos_deg``, ``azimuth_bins_deg``, ``confidence`` (top bin probability) and
    ``mirror_probability`` (bin mass within one bin width of ``-azimuth_deg``, meaningful when
    ``|azimuth| > bin width``).
    """
    if mode not in DECODE_MODES:
        raise ValueError(f"mode must be one of {DECODE_MODES}, got {mode!r}")
    if isinstance(outputs, dict):
        outputs = [outputs[name] for name in OUTPUT_NAMES]
    arrays = [o.detach().cpu().numpy() if isinstance(o, torch.Tensor) else np.asarray(o) for o in outputs]
    logits, sincos, elevation, fov = (a.astype(np.float64) for a in arrays)
    k = logits.shape[-1] if bins is None else bins
    if config is not None and config.azimuth_bins != k:
        raise ValueError(f"outputs have {k} azimuth bins, the config {config.azimuth_bins}")
    width = 360.0 / k
    centres = np.radians(-180.0 + width * (np.arange(k) + 0.5))  # (K,)
    probs = _softmax(logits)  # (B, K)
    top = probs.argmax(axis=1)
    window = (top[:, None] + np.arange(-1, 2)[None, :]) % k  # (B, 3) top bin and neighbours
    w = np.take_along_axis(probs, window, axis=1)
    az_bins = np.degrees(
        np.arctan2((w * np.sin(centres[window])).sum(1), (w * np.cos(centres[window])).sum(1))
    )
    az_sincos = np.degrees(np.arctan2(sincos[:, 0], sincos[:, 1]))
    if mode == "sincos":
        azimuth = az_sincos
    elif mode == "bins":
        azimuth = az_bins
    else:
        azimuth = np.where(angle_error_deg(az_sincos, az_bins) <= 1.5 * width, az_sincos, az_bins)
    azimuth = wrap_deg(azimuth)
    near_mirror = angle_error_deg(np.degrees(centres)[None, :], -azimuth[:, None]) <= width  # (B, K)
    return {
        "azimuth_deg": azimuth,
        "elevation_deg": elevation.reshape(-1),
        "fov_deg": fov.reshape(-1),
        "azimuth_sincos_deg": wrap_deg(az_sincos),
        "azimuth_bins_deg": wrap_deg(az_bins),
        "confidence": probs.max(axis=1),
        "mirror_probability": (probs * near_mirror).sum(axis=1),
    }


def pose_metrics(
    pred_azimuth,
    true_azimuth,
    pred_elevation=None,
    true_elevation=None,
    pred_fov=None,
    true_fov=None,
    *,
    mirror_min_azimuth: float = 15.0,
    mirror_margin: float = 15.0,
) -> dict:
    """Held-out pose metrics (degrees).

    ``mirror_share``: among views with ``|true azimuth| > mirror_min_azimuth`` (where az and -az are
    distinct enough to tell), the share whose prediction is closer to ``-az`` than to ``az`` by more
    than ``mirror_margin`` degrees.
    """
    pa, ta = np.asarray(pred_azimuth, np.float64), np.asarray(true_azimuth, np.float64)
    err = angle_error_deg(pa, ta)
    out: dict = {"views": len(ta)}
    if len(ta) == 0:
        return out
    out.update(
        azimuth_median_deg=float(np.median(err)),
        azimuth_mean_deg=float(np.mean(err)),
        azimuth_acc_15=float(np.mean(err <= 15.0)),
        azimuth_acc_30=float(np.mean(err <= 30.0)),
    )
    eligible = np.abs(wrap_deg(ta)) > mirror_min_azimuth
    mirrored = angle_error_deg(pa, -ta) + mirror_margin < err
    out["mirror_views"] = int(eligible.sum())
    out["mirror_share"] = float(mirrored[eligible].mean()) if eligible.any() else 0.0
    if pred_elevation is not None and true_elevation is not None:
        e = np.abs(np.asarray(pred_elevation, np.float64) - np.asarray(true_elevation, np.float64))
        out["elevation_median_deg"] = float(np.median(e))
    if pred_fov is not None and true_fov is not None:
        f = np.abs(np.asarray(pred_fov, np.float64) - np.asarray(true_fov, np.float64))
        out["fov_median_deg"] = float(np.median(f))
    both = err <= 15.0
    if pred_elevation is not None and true_elevation is not None:
        both = both & (e <= 10.0)
        out["pose_acc_15_10"] = float(np.mean(both))  # azimuth within 15 and elevation within 10
    return out


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
