"""Material assignment for training shapes, after the paper's grouping prior.

Parts usually made of one material share it (all legs, the frame, the seat and back
cushions), and each group's material category follows furniture priors (wood or metal
legs, fabric or leather cushions), so renders look like real furniture, not confetti.
The paper derived its groups from ShapeNet's material segmentation; we state them as
keyword rules over the PartNet leaf names.
"""

from __future__ import annotations

import numpy as np

# (group, keywords in the leaf label path). First match wins, so specific rules go first.
_GROUP_RULES: dict[str, tuple[tuple[str, tuple[str, ...]], ...]] = {
    "chair": (
        ("hardware", ("wheel", "caster", "knob", "lever", "mechanical_control")),
        ("upholstery", ("seat_single_surface", "back_single_surface", "arm_sofa_style", "seat_holistic_frame", "back_holistic_frame", "headrest", "footrest/chair_seat")),
        ("slats", ("back_surface_vertical_bar", "back_surface_horizontal_bar", "seat_surface_bar")),
        ("frame", ("",)),
    ),
    "table": (
        ("hardware", ("handle", "caster", "wheel", "ping_pong_net", "pool_ball")),
        ("top", ("tabletop_surface", "board", "glass", "tabletop_dropleaf", "bench")),
        ("cabinet", ("drawer", "panel", "shelf", "cabinet_door", "keyboard_tray")),
        ("frame", ("",)),
    ),
    "bed": (
        ("mattress", ("mattress",)),
        ("pillow", ("pillow",)),
        ("blanket", ("blanket",)),
        ("headboard", ("headboard",)),
        ("frame", ("",)),
    ),
}

# Probability of each material category per group: leather, fabric, wood, metal, plastic.
_CATEGORY_PRIORS: dict[str, dict[str, tuple[float, float, float, float, float]]] = {
    "chair": {
        "hardware": (0.0, 0.0, 0.0, 0.4, 0.6),
        "upholstery": (0.3, 0.5, 0.1, 0.0, 0.1),
        "slats": (0.0, 0.0, 0.7, 0.15, 0.15),
        "frame": (0.0, 0.0, 0.55, 0.35, 0.1),
    },
    "table": {
        "hardware": (0.0, 0.0, 0.0, 0.7, 0.3),
        "top": (0.0, 0.0, 0.7, 0.1, 0.2),
        "cabinet": (0.0, 0.0, 0.8, 0.1, 0.1),
        "frame": (0.0, 0.0, 0.55, 0.4, 0.05),
    },
    "bed": {
        "mattress": (0.0, 1.0, 0.0, 0.0, 0.0),
        "pillow": (0.05, 0.95, 0.0, 0.0, 0.0),
        "blanket": (0.0, 1.0, 0.0, 0.0, 0.0),
        "headboard": (0.2, 0.3, 0.5, 0.0, 0.0),
        "frame": (0.03, 0.02, 0.7, 0.2, 0.05),
    },
}

# Groups that often share one material with another group (slats with the frame, a
# table's base with its top): (group, joins, probability).
_MERGES: dict[str, tuple[tuple[str, str, float], ...]] = {
    "chair": (("slats", "frame", 0.6),),
    "table": (("frame", "top", 0.45), ("cabinet", "top", 0.6)),
    "bed": (("headboard", "frame", 0.5),),
}

# A group holding a padded part (a cushion, a sofa's covered body, a padded headboard) is covered in
# fabric or leather: real cushions are almost never wood or plastic, and a world with smooth,
# brightly coloured plastic cushions taught the material network that velvet is plastic.
_PADDED_PRIOR = (0.35, 0.65, 0.0, 0.0, 0.0)

MATERIAL_CATEGORIES = ("leather", "fabric", "wood", "metal", "plastic")
# Every (category, group) pair, in a fixed order: the material network's part context (tmt.vision.regions).
MATERIAL_GROUPS = tuple(f"{c}/{group}" for c, rules in _GROUP_RULES.items() for group, _ in rules)


def material_group(category: str, label: str) -> str:
    """The material group of a label path (``frame`` when nothing more specific matches)."""
    for group, keywords in _GROUP_RULES[category]:
        if any(k in label for k in keywords):
            return group
    return "frame"


def category_support(category: str, group: str) -> tuple[str, ...]:
    """The material categories a group's parts can take in this world: those its own prior gives and, where
    the group can share another group's material (``_MERGES``), that group's. Padded parts add none: the
    groups that hold them (upholstery, headboard, pillow) already allow fabric and leather."""
    priors = _CATEGORY_PRIORS[category]
    groups = [group] + [target for source, target, _ in _MERGES[category] if source == group]
    return tuple(c for k, c in enumerate(MATERIAL_CATEGORIES) if any(priors[g][k] > 0 for g in groups))


# The categories a padded part (and every part of its group) takes in this world: fabric or leather.
PADDED_CATEGORIES = tuple(c for c, p in zip(MATERIAL_CATEGORIES, _PADDED_PRIOR) if p > 0)


def is_padded(part_name: str) -> bool:
    """The generator names its padded parts ``..._cushion`` (``tmt.shapes.families``); files may say ``Cushion``."""
    return "cushion" in part_name.lower()


def assign_materials(
    category: str, labels: list[str], library, rng: np.random.Generator, padded: list[bool] | None = None
) -> list[int]:
    """A material id for each part label, shared within groups and drawn by the priors.

    ``library`` needs ``by_category(name) -> list of specs with .id``. ``padded`` flags the parts that
    are padded (``is_padded`` of their names): a group with one draws fabric or leather.
    """
    groups = [material_group(category, lab) for lab in labels]
    present = sorted(set(groups))
    joined = {g: g for g in present}
    for group, target, p in _MERGES[category]:
        if group in joined and target in joined and rng.random() < p:
            joined[group] = target
    padded_roots = {joined[g] for g, soft in zip(groups, padded or []) if soft}
    chosen: dict[str, int] = {}
    for group in present:
        root = joined[group]
        if root in chosen:
            chosen[group] = chosen[root]
            continue
        probs = np.asarray(_PADDED_PRIOR if root in padded_roots else _CATEGORY_PRIORS[category][root])
        mat_category = MATERIAL_CATEGORIES[int(rng.choice(len(probs), p=probs / probs.sum()))]
        specs = library.by_category(mat_category)
        chosen[root] = chosen[group] = int(specs[int(rng.integers(len(specs)))].id)
    return [chosen[g] for g in groups]


def assign_part_materials(category: str, parts, library, rng: np.random.Generator) -> list[int]:
    """``assign_materials`` for generated parts (``.label``, ``.name``), their padded ones told by name."""
    return assign_materials(category, [p.label for p in parts], library, rng, [is_padded(p.name) for p in parts])
