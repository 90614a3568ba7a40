"""The evaluation's measures: the paper's part metrics, an image metric in place of its user study,
and a Fréchet distance over features of a network trained here.

* Mat-acc / Cat-acc: the share of parts whose assigned material (its category) is the true one;
  Mat-dis: the mean perceptual distance D[assigned, true] (the library's L2-Lab distance matrix).
  Also given divided by the mean off-diagonal D, so the figure sits on a scale comparable to the paper's.
* L2-Lab: the shape rendered from the exemplar's view with the assigned materials against the same
  render with the true ones (the ground-truth transfer); mean CIE Lab distance over the object's pixels.
* FID-style distance: the Fréchet distance between Gaussians fitted to the 128-D embeddings that our
  material network (``models/material.onnx``, its ``embedding`` output) gives to the whole-object renders of
  a method's results and of the ground-truth transfers (no Inception network exists here).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import linalg

from services.models import OnnxModel
from services.preprocess import framed
from tmt.render.lights import Light, LightRig


def part_scores(
    assigned: list[int], truth: list[int | None], D: np.ndarray, material_category: np.ndarray
) -> dict:
    """Per-part outcomes where the truth is defined (``None``: no ground truth for that part)."""
    pairs = [(a, t) for a, t in zip(assigned, truth) if t is not None]
    return {
        "mat": [int(a == t) for a, t in pairs],
        "cat": [int(material_category[a] == material_category[t]) for a, t in pairs],
        "dis": [float(D[a, t]) for a, t in pairs],
    }


def summarise(scores: list[dict], mean_offdiag: float) -> dict:
    """Pool per-pair part scores: Mat-acc and Cat-acc in %, Mat-dis and its normalised value."""
    mat = [v for s in scores for v in s["mat"]]
    cat = [v for s in scores for v in s["cat"]]
    dis = [v for s in scores for v in s["dis"]]
    if not mat:
        return {"parts": 0, "mat_acc": None, "cat_acc": None, "mat_dis": None, "mat_dis_norm": None}
    return {
        "parts": len(mat),
        "mat_acc": round(100 * float(np.mean(mat)), 2),
        "cat_acc": round(100 * float(np.mean(cat)), 2),
        "mat_dis": round(float(np.mean(dis)), 2),
        "mat_dis_norm": round(float(np.mean(dis)) / mean_offdiag, 3),
    }


def mean_offdiagonal(D: np.ndarray) -> float:
    n = len(D)
    return float((D.sum() - np.trace(D)) / (n * n - n))


def rig_from_json(data: dict) -> LightRig:
    lights = tuple(
        Light(
            lt["kind"], tuple(lt["color"]), lt["intensity"], tuple(lt["direction"]), lt.get("distance", 0.0)
        )
        for lt in data["lights"]
    )
    return LightRig(data["name"], data["ambient"], lights)


def lab_distance(rgb_a: np.ndarray, rgb_b: np.ndarray, mask: np.ndarray) -> float:
    """Mean CIE Lab (L2) distance between two sRGB uint8 images over ``mask``."""
    lab_a = cv2.cvtColor(rgb_a.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
    lab_b = cv2.cvtColor(rgb_b.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
    return float(np.linalg.norm(lab_a - lab_b, axis=-1)[mask].mean()) if mask.any() else 0.0


def embeddings(model: OnnxModel, images: list[np.ndarray], masks: list[np.ndarray]) -> np.ndarray:
    """(N, 128) material-network embeddings of whole objects (the object's mask is the region)."""
    from services.predict import backbone_for, head_context, head_detail, head_spread, region_descriptors

    backbone = backbone_for(model)
    whole = head_context(model, None, None, 1)  # the whole object: no one part's group
    descriptors = []
    for rgb, mask in zip(images, masks):
        crop, crop_mask = framed(rgb, mask, model.sidecar)
        detail = head_detail(model, max(rgb.shape[:2]))  # a render: its own side bounds the object's pixels
        descriptors.append(region_descriptors(backbone, crop, [crop_mask], whole, detail=detail, spread=head_spread(model)))
    return model.run(region=np.concatenate(descriptors))["embedding"].astype(np.float64)


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """||mu_a - mu_b||² + Tr(S_a + S_b - 2 (S_a S_b)^½) between Gaussians fitted to two feature sets."""
    mu_a, mu_b = a.mean(0), b.mean(0)
    s_a, s_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    root = np.real(linalg.sqrtm(s_a @ s_b))
    return float(((mu_a - mu_b) ** 2).sum() + np.trace(s_a + s_b - 2 * root))
