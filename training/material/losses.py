"""The material prediction losses (paper section 4.2 and supplement "Material prediction").

    L_p      = L_metric + L_class
    L_metric = alpha1 L_tri + alpha2 L_sim        (alpha1 = alpha2 = 1)
    L_class  = alpha3 L_cat + alpha4 L_mat + alpha5 L_dis   (alpha3 = 0.5, alpha4 = 1, alpha5 = 10)

and the fine-tuning consistency loss L_c (section 4.3). ``D`` is the (n, n) perceptual distance
matrix of the material library.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class LossWeights:
    alpha1: float = 1.0  # L_tri
    alpha2: float = 1.0  # L_sim
    alpha3: float = 0.5  # L_cat
    alpha4: float = 1.0  # L_mat
    alpha5: float = 10.0  # L_dis
    margin: float = 0.5  # mu of L_tri (the paper does not give its value)

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------- triplets


def sample_material_triplets(
    D: np.ndarray,
    categories: np.ndarray,
    *,
    materials: np.ndarray | None = None,
    per_reference: int = 8,
    rng: np.random.Generator,
) -> np.ndarray:
    """The pre-sampled material triplets A^M, after the paper's rule.

    For each reference material ``r``, up to ``per_reference`` positives ``a`` are drawn at random
    from the other materials of ``r``'s category; each positive's negative ``b`` is the material of
    another category that is farther from ``r`` than ``a`` (``D[r, b] > D[r, a]``) but the closest
    such (``D[r, b] < D[r, x]`` for every other candidate ``x``). A positive with no such negative
    gives no triplet.

    Parameters
    ----------
    D : (n, n) float
    categories : (n,) int
        Category index of each material.
    materials : (k,) int, optional
        Restrict r, a and b to these ids (the materials that have training images: a triplet of
        materials without images could never appear in a batch). Defaults to all.

    Returns
    -------
    (T, 3) int64
        Rows (m_r, m_a, m_b), unique, sorted.
    """
    D = np.asarray(D, dtype=np.float64)
    categories = np.asarray(categories)
    pool = np.arange(len(D)) if materials is None else np.unique(np.asarray(materials, dtype=np.int64))
    rows = []
    for r in pool.tolist():
        same = pool[(categories[pool] == categories[r]) & (pool != r)]
        other = pool[categories[pool] != categories[r]]
        if len(same) == 0 or len(other) == 0:
            continue
        positives = rng.choice(same, size=min(per_reference, len(same)), replace=False)
        d_pos = D[r, positives]  # (P,)
        d_neg = D[r, other]  # (N,)
        farther = d_neg[None, :] > d_pos[:, None]  # (P, N)
        masked = np.where(farther, d_neg[None, :], np.inf)
        best = masked.argmin(axis=1)
        ok = np.isfinite(masked[np.arange(len(positives)), best])
        for a, b in zip(positives[ok].tolist(), other[best[ok]].tolist()):
            rows.append((r, a, b))
    if not rows:
        return np.zeros((0, 3), dtype=np.int64)
    return np.unique(np.asarray(rows, dtype=np.int64), axis=0)


def triplet_codes(triplets: np.ndarray | torch.Tensor, n_materials: int) -> torch.Tensor:
    """Encode (T, 3) material triplets as sorted int64 codes ``(r * n + a) * n + b`` for fast membership."""
    t = torch.as_tensor(triplets, dtype=torch.int64).reshape(-1, 3)
    return torch.sort((t[:, 0] * n_materials + t[:, 1]) * n_materials + t[:, 2]).values


def batch_triplets(
    materials: torch.Tensor,
    codes: torch.Tensor,
    n_materials: int,
    *,
    max_triplets: int | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """B^A: every (r, a, b) of images in the batch whose materials form a triplet of A^M.

    Parameters
    ----------
    materials : (B,) int64
        Material id of each image in the batch.
    codes : (T,) int64
        :func:`triplet_codes` of A^M.

    Returns
    -------
    (K, 3) int64
        Batch indices; at most ``max_triplets`` rows (a random subset) when given.
    """
    m = materials.to(torch.int64)
    c = (m[:, None, None] * n_materials + m[None, :, None]) * n_materials + m[None, None, :]  # (B, B, B)
    idx = torch.isin(c, codes.to(c.device)).nonzero()  # (K, 3)
    if max_triplets is not None and len(idx) > max_triplets:
        keep = torch.randperm(len(idx), generator=generator, device="cpu")[:max_triplets]
        idx = idx[keep.to(idx.device)]
    return idx


def _triplet_distances(embedding: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    f_r, f_a, f_b = embedding[idx[:, 0]], embedding[idx[:, 1]], embedding[idx[:, 2]]
    return (f_r - f_a).pow(2).sum(-1), (f_r - f_b).pow(2).sum(-1)  # squared L2, (K,) each


def triplet_loss(embedding: torch.Tensor, idx: torch.Tensor, margin: float) -> torch.Tensor:
    """L_tri = mean over B^A of [||f_r - f_a||^2 - ||f_r - f_b||^2 + mu]_+ ; 0 (with a graph) when B^A is empty."""
    if len(idx) == 0:
        return embedding.sum() * 0.0
    d_ra, d_rb = _triplet_distances(embedding, idx)
    return F.relu(d_ra - d_rb + margin).mean()


def similarity_loss(embedding: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """L_sim = -mean log(s_ra / (s_ra + s_rb)), s_xy = 1 / (1 + ||f_x - f_y||^2).

    Computed as log1p(s_rb / s_ra) = log1p((1 + d_ra) / (1 + d_rb)), which never takes the log of 0.
    """
    if len(idx) == 0:
        return embedding.sum() * 0.0
    d_ra, d_rb = _triplet_distances(embedding, idx)
    return torch.log1p((1.0 + d_ra) / (1.0 + d_rb)).mean()


# --------------------------------------------------------------------------- classification


def category_loss(category_logits: torch.Tensor, category: torch.Tensor) -> torch.Tensor:
    """L_cat: cross entropy over material categories."""
    return F.cross_entropy(category_logits, category)


def material_loss(material_logits: torch.Tensor, material: torch.Tensor) -> torch.Tensor:
    """L_mat: cross entropy over material labels."""
    return F.cross_entropy(material_logits, material)


def distance_loss(material_logits: torch.Tensor, material: torch.Tensor, D: torch.Tensor) -> torch.Tensor:
    """L_dis = mean over the batch of m_p^T D_idx(m_gt): the expected perceptual distance of the prediction.

    ``m_p`` = softmax(material_logits) (B, n); ``D`` (n, n) is symmetric, so row and column agree.
    """
    probs = material_logits.softmax(dim=-1)  # (B, n)
    return (probs * D[material]).sum(-1).mean()


def normalised_distances(D: np.ndarray | torch.Tensor, mode: str = "mean") -> torch.Tensor:
    """Scale D for L_dis: ``mean`` divides by the mean off-diagonal distance, ``max`` by the largest, ``none`` keeps it.

    The paper's D (L2-lab between rendered images) has an unstated scale; ours averages about 35, so
    alpha5 = 10 on raw distances would outweigh the cross entropies a hundredfold. Normalising keeps
    the paper's weights meaningful; evaluation (Mat-dis) always reports raw D.
    """
    D = torch.as_tensor(np.asarray(D), dtype=torch.float32)
    if mode == "none":
        return D
    off = D[~torch.eye(len(D), dtype=torch.bool)]
    scale = off.mean() if mode == "mean" else off.max() if mode == "max" else None
    if scale is None:
        raise ValueError(f"unknown normalisation {mode!r}")
    return D / scale


def metric_loss(
    embedding: torch.Tensor, idx: torch.Tensor, weights: LossWeights
) -> tuple[torch.Tensor, dict[str, float]]:
    """L_metric = alpha1 L_tri + alpha2 L_sim; returns the total and the terms (floats, for logging)."""
    l_tri = triplet_loss(embedding, idx, weights.margin)
    l_sim = similarity_loss(embedding, idx)
    total = weights.alpha1 * l_tri + weights.alpha2 * l_sim
    return total, {"l_tri": l_tri.item(), "l_sim": l_sim.item(), "triplets": float(len(idx))}


def class_loss(
    category_logits: torch.Tensor,
    material_logits: torch.Tensor,
    category: torch.Tensor,
    material: torch.Tensor,
    D: torch.Tensor,
    weights: LossWeights,
    *,
    use_distance: bool = True,
) -> tuple[torch.Tensor, dict[str, float]]:
    """L_class = alpha3 L_cat + alpha4 L_mat (+ alpha5 L_dis when ``use_distance``; Setting 1 leaves it out)."""
    l_cat = category_loss(category_logits, category)
    l_mat = material_loss(material_logits, material)
    total = weights.alpha3 * l_cat + weights.alpha4 * l_mat
    terms = {"l_cat": l_cat.item(), "l_mat": l_mat.item()}
    if use_distance:
        l_dis = distance_loss(material_logits, material, D)
        total = total + weights.alpha5 * l_dis
        terms["l_dis"] = l_dis.item()
    return total, terms


# --------------------------------------------------------------------------- fine-tuning


def consistency_loss(
    probs_o: torch.Tensor,
    probs_p: torch.Tensor,
    region_part: torch.Tensor,
    region_area: torch.Tensor,
    D: torch.Tensor,
    *,
    reduction: str = "sum",
) -> torch.Tensor:
    """L_c = sum over matched parts k of sum_t w_t L_dis(m_O^{i_k}, m_P^{j_k, t}) (paper eq. "cons").

    Parameters
    ----------
    probs_o : (K, n) float
        Material probabilities of predictor O for the K matched parts of the (O_c^, O_s) pair.
    probs_p : (R, n) float
        Material probabilities of predictor P for the over-segmented regions of the (P_c, P_s^) pair.
    region_part : (R,) int64
        For each region, the matched part k (0..K-1) it subdivides.
    region_area : (R,) float
        Region areas; the weights w_t are the areas normalised within each part.
    D : (n, n) float

    With probability vectors on both sides L_dis generalises to the expected distance m_O^T D m_P
    (one-hot on either side gives the paper's form). Detach one side to fine-tune only the other
    predictor. ``reduction="mean"`` averages over parts instead of the paper's sum.
    """
    region_part = region_part.to(torch.int64)
    area = region_area.to(probs_p.dtype)
    total_area = torch.zeros(len(probs_o), dtype=area.dtype, device=area.device).index_add_(
        0, region_part, area
    )
    w = area / total_area[region_part].clamp_min(torch.finfo(area.dtype).tiny)  # (R,)
    dist = ((probs_o[region_part] @ D) * probs_p).sum(-1)  # (R,) expected distance of each pair
    per_part = torch.zeros(len(probs_o), dtype=dist.dtype, device=dist.device).index_add_(
        0, region_part, w * dist
    )
    if reduction == "sum":
        return per_part.sum()
    if reduction == "mean":
        return per_part.mean()
    raise ValueError(f"unknown reduction {reduction!r}")
