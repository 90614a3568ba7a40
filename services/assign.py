"""Material assignment from the two (colour, segmentation) pairs (paper section 4.3).

A label's parts read the photo three ways: the exemplar pair (P_c, P̂_s), its sub-regions' predictions
averaged by area; the photo region they cover at the estimated pose (the projection warped onto the
photo's silhouette, ``services.photo_alignment``); and the photo's own segmentation's segment of the label
(``services.photo_segmentation``). Each reading that has the label votes with its share (``SEGMENT_SHARE``
for the segmentation, the rest split by ``PHOTO_SHARE``). Where the region at the pose is a label's only
photo reading, the projection pair (Ô_c, O_s) votes beside it (``LONE_POSE_PROJECTION``). A part no photo
reading has takes the prediction made on the projection pair. A part hidden in the projection as well inherits from
a visible part with the same label, else the same material group (legs with legs, frame with frame),
else the whole object's mean, so every part gets a material. Then each part's reading is blended with its material
group's (``GROUP_SHARE``: the frame's legs, rails and posts are mostly one material). Last, a part keeps only the material categories
its group can have in the world the networks learnt, where real furniture agrees (``WORLD_SUPPORT``: legs are
never fabric, casters never wood, a mattress is cloth) and its readings give those any weight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tmt.data.assign import (
    MATERIAL_CATEGORIES,
    PADDED_CATEGORIES,
    category_support,
    is_padded,
    material_group,
)
from tmt.labels.names import words

EXEMPLAR_PAIR = "exemplar_pair"
PROJECTION_PAIR = "projection_pair"
PHOTO_PROJECTION = "photo_projection"
# The share of a part's photo region at the estimated pose in its prediction beside its P̂_s regions.
# Chosen on tmt eval and tmt eval --real (docs/ablations.md): P̂_s alone puts a label on the wrong pixels
# often enough that a real photo's colour comes back 12.5 CIEDE2000 off, blended (pooled by label) 9.2.
PHOTO_SHARE = 0.5
PHOTO_SEGMENTATION = "photo_segmentation"
# The share of the photo's own segmentation (services.photo_segmentation) in a label's prediction; the rest
# is split as above between P̂_s and the photo region at the pose. Chosen on tmt eval and tmt eval --real
# (docs/ablations.md, session 19): 0.5 and 0.67 tie on synthetic pairs, 0.67 is a point better on real photos.
SEGMENT_SHARE = 0.67
# The projection pair's weight against the region at the pose when that region is a label's only photo reading.
# Measured on tmt eval and tmt eval --real (docs/ablations.md, session 20): neutral there (Cat-acc -0.09, real pool
# -1 group, look-alike +-1), and GlamVelvetSofa's legs and feet come back metal from 10 of its 18 real photos' parts, not 6.
LONE_POSE_PROJECTION = 1.0
# The share of a part's material group (``tmt.data.assign.material_group``: a chair's frame, a bed's frame, the
# upholstery) in its prediction: parts usually made of one material share it (all legs, rails and posts of a bed
# frame), so a label that P̂_s puts on the wrong pixels (a bed's thin side bars on its mattress) is outvoted by the
# group's other labels, each label counted once and weighted by the pixels its readings cover. Measured on the
# held-out benchmark's 2,205 scored parts (ours, Cat-acc) and the real set (pool / look-alike groups right), session
# 31: 0 -> 86.8 / 69.7 / 71.2; 0.3 -> 87.7 / 71.1 / 71.5; 0.5 -> 87.9 / 71.1 / 71.5; 0.7 -> 88.9 / 70.0 / 71.7;
# 1 (one material per group) -> 86.5 / 68.6 / 71.5: a label's own reading still matters, so half.
GROUP_SHARE = 0.5
# Keep a part's probabilities to the categories its material group takes in the training world
# (``tmt.data.assign.category_support``), in the parts of an object where that holds of real furniture too: a
# chair's base (legs, casters, glides), a table, a bed's sleep area. The head sees the group but was trained with a
# quarter of the groups swapped (context noise), so legs read on the wrong pixels (a sofa's body at the pose) came
# back fabric. Backs, seats and arms are left free: PartNet labels a part's structure, and a back built of frame
# bars may still be covered in the photo's upholstery (measured in docs/ablations.md, session 23).
WORLD_SUPPORT = {"chair": ("chair/chair_base",), "table": ("table",), "bed": ("bed/bed_unit/bed_sleep_area",)}
# Words furniture files name a covered part with (Khronos' `SheenChair_fabric`, `GlamVelvetSofa_fabric`): such a
# part is upholstered, fabric or leather, whatever its geometry reads as; the photo says which and its colour.
COVERING_WORDS = frozenset({"fabric", "leather", "velvet", "upholstery", "upholstered", "textile", "cloth", "suede"})


# And the words for a rigid part (`SheenChair_wood`, `legs_metal`): wood, metal or plastic, never upholstery, the
# photo saying which of the three.
RIGID_WORDS = frozenset({"wood", "wooden", "timber", "metal", "steel", "iron", "aluminium", "aluminum", "chrome", "plastic"})
RIGID_CATEGORIES = ("wood", "metal", "plastic")


def _name_words(name: str) -> set[str]:
    """A name's words, not split inside a run of letters: ``SheenChair_wood`` is ``sheenchair`` and ``wood``, so a
    model's name (``GlamVelvetSofa``) is one word and names no material."""
    return set(words(name, split_case=False))


def named_upholstered(name: str) -> bool:
    """A cushion (``is_padded``), or a name with a covering word as one of its words: ``seat_fabric`` and
    ``Sofa_Leather`` are, ``SheenWoodLeatherSofa_wood`` (a model's name run together) is not."""
    return is_padded(name) or not COVERING_WORDS.isdisjoint(_name_words(name))


def named_rigid(name: str) -> bool:
    """A name with a rigid material's word as one of its words (``SheenChair_wood``, ``frame-steel``)."""
    return not RIGID_WORDS.isdisjoint(_name_words(name))


@dataclass
class RegionPrediction:
    """Material probabilities for one image region: ``probs`` (n_materials,), ``area`` in pixels."""

    probs: np.ndarray
    area: int


@dataclass
class PartAssignment:
    name: str
    label: str
    material_id: int
    confidence: float
    source: str
    alternatives: list[tuple[int, float]]  # (material id, score), best first, the chosen one excluded
    probs: np.ndarray = field(repr=False)
    inherited_from: str | None = None


def _weighted(regions: list[RegionPrediction]) -> np.ndarray:
    areas = np.array([r.area for r in regions], dtype=np.float64)
    probs = np.stack([r.probs for r in regions])  # (R, M)
    return (probs * areas[:, None]).sum(0) / areas.sum()


def _within_support(
    probs: np.ndarray, category: str, name: str, label: str, material_category: np.ndarray | None
) -> np.ndarray:
    """``probs`` with the materials of categories the part never has set to zero and the rest scaled to the same
    total; unchanged when those hold (almost) nothing, so a part is never left without a material. A cushion (by
    its name, as the generator names its padded parts) or a part its file names after a covering
    (``named_upholstered``) is fabric or leather wherever it sits; other parts keep to
    their group's categories under ``WORLD_SUPPORT``, else, when their file names them after a rigid material
    (``named_rigid``), to wood, metal or plastic. ``material_category`` indexes ``MATERIAL_CATEGORIES`` (the
    heads' sidecars list them in that order)."""
    if material_category is None:
        return probs
    if named_upholstered(name):  # upholstered whatever its label, as every padded part of the world
        support = PADDED_CATEGORIES
    elif label.startswith(WORLD_SUPPORT.get(category, ())):
        support = category_support(category, material_group(category, label))
    elif named_rigid(name):  # a back frame its file calls wood is not the photo's upholstery
        support = RIGID_CATEGORIES
    else:
        return probs
    allowed = [MATERIAL_CATEGORIES.index(c) for c in support]
    kept = np.where(np.isin(material_category, allowed), probs, 0.0)
    if kept.sum() <= 1e-6 * probs.sum():
        return probs
    return kept * (probs.sum() / kept.sum())


def _group_readings(
    category: str, parts: list[tuple[str, str]], chosen: list, covered: list[float]
) -> dict[str, np.ndarray]:
    """Per material group read from two or more labels: the mean of its labels' readings, each label once (its first
    part with a reading), weighted by the pixels behind it."""
    seen: dict[str, tuple[str, np.ndarray, float]] = {}
    for (_, label), entry, area in zip(parts, chosen, covered):
        if entry is not None and label not in seen and area > 0:
            seen[label] = (material_group(category, label), entry[0], area)
    groups: dict[str, list[tuple[np.ndarray, float]]] = {}
    for group, probs, area in seen.values():
        groups.setdefault(group, []).append((probs, area))
    return {
        group: sum(a * p for p, a in members) / sum(a for _, a in members)
        for group, members in groups.items()
        if len(members) > 1
    }


def _best_material(probs: np.ndarray, material_category: np.ndarray | None) -> int:
    """The most probable material, within the most probable category when categories are given: legs whose
    probability is 0.65 wood, spread over many woods, and 0.28 one cast iron are wood."""
    if material_category is None:
        return int(np.argmax(probs))
    totals = np.bincount(material_category, weights=probs)
    within = np.where(material_category == int(np.argmax(totals)), probs, -1.0)
    return int(np.argmax(within))


def assign_parts(
    category: str,
    parts: list[tuple[str, str]],
    exemplar_regions: dict[str, list[RegionPrediction]],
    projection_regions: dict[int, list[RegionPrediction]],
    *,
    top_k: int = 3,
    photo_regions: dict[int, list[RegionPrediction]] | None = None,
    material_category: np.ndarray | None = None,
    segment_regions: dict[str, list[RegionPrediction]] | None = None,
) -> list[PartAssignment]:
    """Choose a material for every part.

    Parameters
    ----------
    parts : (name, label path) per part, in the shape's order.
    exemplar_regions : label path -> predictions on the exemplar pair's sub-regions of that label.
    projection_regions : part index -> predictions on the projection pair for that part's mask.
    photo_regions : part index -> predictions on the photo region the part covers at the estimated pose
        (pooled over the parts of each label).
    material_category : (M,) each material's category index. Given, a part takes the most probable
        category first (its materials' summed probability), then that category's best material.
    segment_regions : label path -> predictions on the photo segmentation's segment of that label.
    """
    # The photo regions pooled by label, as P̂_s's are: parts of one label (four legs) keep one material.
    photo_regions = photo_regions or {}
    photo_by_label: dict[str, list[RegionPrediction]] = {}
    for index, regions in photo_regions.items():
        photo_by_label.setdefault(parts[index][1], []).extend(regions)
    segment_regions = segment_regions or {}
    chosen: list[tuple[np.ndarray, str] | None] = []
    covered: list[float] = []  # the pixels behind each part's reading
    for index, (_, label) in enumerate(parts):
        votes = []  # (weight, probabilities) from each source that has the label
        if exemplar_regions.get(label):
            votes.append(((1.0 - SEGMENT_SHARE) * (1.0 - PHOTO_SHARE), _weighted(exemplar_regions[label])))
        if segment_regions.get(label):
            votes.append((SEGMENT_SHARE, _weighted(segment_regions[label])))
        # A part with no region of its own at the pose still shares its label's (one material per label).
        if photo_by_label.get(label) and (votes or photo_regions.get(index)):
            alone = not votes
            votes.append(((1.0 - SEGMENT_SHARE) * PHOTO_SHARE, _weighted(photo_by_label[label])))
            if alone and projection_regions.get(index):
                # Neither P̂_s nor the segmentation finds the label, so the region at the pose is where the pose
                # puts the part, often on another one (a sofa's thin legs on its body): the projection pair
                # votes beside it.
                votes.append((votes[0][0] * LONE_POSE_PROJECTION, _weighted(projection_regions[index])))
        covered.append(
            sum(r.area for r in exemplar_regions.get(label, []) + segment_regions.get(label, []) + photo_by_label.get(label, []))
            or sum(r.area for r in projection_regions.get(index, []))
        )
        if votes:
            total = sum(w for w, _ in votes)
            probs = sum(w * p for w, p in votes) / total
            if exemplar_regions.get(label):
                source = EXEMPLAR_PAIR
            elif photo_by_label.get(label):
                source = PHOTO_PROJECTION
            else:
                source = PHOTO_SEGMENTATION
            chosen.append((probs, source))
        elif projection_regions.get(index):
            chosen.append((_weighted(projection_regions[index]), PROJECTION_PAIR))
        else:
            chosen.append(None)

    inherited: dict[int, int] = {}
    for index, entry in enumerate(chosen):
        if entry is not None:
            continue
        label = parts[index][1]
        group = material_group(category, label)
        donors = [j for j, e in enumerate(chosen) if e is not None and parts[j][1] == label]
        donors = donors or [j for j, e in enumerate(chosen) if e is not None and material_group(category, parts[j][1]) == group]
        if donors:
            inherited[index] = donors[0]
    visible = [e for e in chosen if e is not None]
    if not visible:
        raise ValueError("no part received a prediction: the projection and the exemplar share no pixels")
    fallback = (np.mean([e[0] for e in visible], axis=0), PROJECTION_PAIR)
    by_group = _group_readings(category, parts, chosen, covered) if GROUP_SHARE > 0 else {}

    out = []
    for index, (name, label) in enumerate(parts):
        donor = inherited.get(index)
        entry = chosen[index] or (chosen[donor] if donor is not None else fallback)
        probs, source = entry
        group = by_group.get(material_group(category, label))
        if group is not None:
            probs = (1.0 - GROUP_SHARE) * probs + GROUP_SHARE * group
        probs = _within_support(probs, category, name, label, material_category)
        best = _best_material(probs, material_category)
        ranked = [m for m in np.argsort(-probs, kind="stable")[: top_k + 1] if m != best][:top_k]
        out.append(
            PartAssignment(
                name=name,
                label=label,
                material_id=best,
                confidence=float(probs[best]),
                source=source,
                alternatives=[(int(m), float(probs[m])) for m in ranked],
                probs=probs,
                inherited_from=parts[donor][0] if donor is not None and chosen[index] is None else None,
            )
        )
    return out
