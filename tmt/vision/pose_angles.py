"""Azimuth and elevation arithmetic and the decoding of the pose network's outputs.

numpy only (no torch), so the service decodes onnxruntime outputs with the very code the
training loop uses for its metrics.
"""

from __future__ import annotations

import numpy as np

OUTPUT_NAMES = ("azimuth_logits", "azimuth_sincos", "elevation_deg", "fov_deg")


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


def decode(outputs, config=None, *, mode: str = "hybrid", bins: int | None = None) -> dict:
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
    arrays = [
        o.detach().cpu().numpy() if hasattr(o, "detach") else np.asarray(o) for o in outputs
    ]  # torch or numpy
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
