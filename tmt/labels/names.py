"""Part labels and categories from the names people give nodes, meshes and materials.

``Vocabulary.resolve`` knows PartNet's own paths (``chair_seat/seat_surface``, ``leg_2``). Files made in
a DCC tool say ``Seat_Cushion.001``, ``BackRest``, ``Legs`` or ``TableTop``: these are split into words
(case, separators, numbering and plurals ignored) and matched against the words furniture makers use,
most specific first, so ``armrest`` is an arm before ``rest`` could be anything else.
"""

from __future__ import annotations

import itertools
import re

from tmt.labels import CATEGORIES, vocabulary

_CHAIR_BASE = "chair/chair_base/regular_leg_base"
_TABLE = "table/regular_table"
_TABLE_BASE = f"{_TABLE}/table_base"
_BED_FRAME = "bed/bed_unit/bed_frame"

# (words, label path); the first rule with a word in the name wins, so specific words come first.
# Targets are labels the generator uses, so the translation network has seen them.
WORD_RULES: dict[str, tuple[tuple[tuple[str, ...], str], ...]] = {
    "chair": (
        (("headrest", "headrests", "neckrest"), "chair/chair_head/headrest"),
        (("footrest", "ottoman", "footstool"), "chair/footrest/chair_seat/seat_surface"),
        (("armrest", "arm", "armpad"), "chair/chair_arm/arm_horizontal_bar"),
        (("backrest", "back", "backcushion", "backseat", "lumbar"), "chair/chair_back/back_surface/back_single_surface"),
        (("slat", "spindle", "spoke"), "chair/chair_back/back_surface/back_surface_vertical_bar"),
        (("seat", "cushion", "pad", "seatcushion", "upholstery"), "chair/chair_seat/seat_surface/seat_single_surface"),
        (("wheel", "caster", "castor"), "chair/chair_base/star_leg_base/star_leg_set/caster/wheel"),
        (("lever", "knob", "handle"), "chair/chair_base/star_leg_base/mechanical_control/lever"),
        (("gaslift", "cylinder", "column", "pedestal"), "chair/chair_base/pedestal_base/pedestal"),
        (("stretcher", "rung", "crossbar", "brace"), f"{_CHAIR_BASE}/bar_stretcher"),
        (("rocker",), f"{_CHAIR_BASE}/rocker"),
        (("runner", "sled", "skid"), f"{_CHAIR_BASE}/runner"),
        (("foot", "glide", "glider", "cap"), "chair/chair_base/foot_base/foot"),
        (("leg", "base", "stand"), f"{_CHAIR_BASE}/leg"),
        (("frame", "apron", "rail", "support"), "chair/chair_seat/seat_frame/seat_frame_bar"),
    ),
    "table": (
        (("glass",), f"{_TABLE}/tabletop/tabletop_surface/glass"),
        (("tabletop", "top", "desktop", "worktop", "countertop", "surface", "board", "plank", "leaf"),
         f"{_TABLE}/tabletop/tabletop_surface/board"),
        (("handle", "knob", "pull"), f"{_TABLE_BASE}/drawer_base/drawer/handle"),
        (("drawer",), f"{_TABLE_BASE}/drawer_base/drawer/drawer_box/drawer_front"),
        (("shelf", "undershelf"), f"{_TABLE_BASE}/drawer_base/shelf"),
        (("door", "panel", "side", "cabinet"), f"{_TABLE_BASE}/drawer_base/vertical_side_panel"),
        (("apron", "skirt", "rail", "frame"), f"{_TABLE}/tabletop/tabletop_frame/bar"),
        (("stretcher", "crossbar", "rung", "brace"), f"{_TABLE_BASE}/regular_leg_base/bar_stretcher"),
        (("runner", "trestle", "foot", "feet"), f"{_TABLE_BASE}/regular_leg_base/runner"),
        (("pedestal", "column", "stem", "post"), f"{_TABLE_BASE}/pedestal_base/pedestal"),
        (("connector", "bracket"), f"{_TABLE_BASE}/regular_leg_base/tabletop_connector"),
        (("leg", "base", "stand"), f"{_TABLE_BASE}/regular_leg_base/leg"),
    ),
    "bed": (
        (("headboard", "bedhead", "head"), f"{_BED_FRAME}/headboard"),
        (("footboard", "foot"), f"{_BED_FRAME}/bed_side_surface/bed_side_surface_panel"),
        (("mattress", "matress", "topper"), "bed/bed_unit/bed_sleep_area/mattress"),
        (("pillow", "cushion", "bolster", "pillowcase"), "bed/bed_unit/bed_sleep_area/pillow"),
        (("blanket", "duvet", "quilt", "comforter", "sheet", "bedspread", "throw", "cover", "linen", "bedding"),
         "bed/bed_unit/bed_sleep_area/blanket"),
        (("rung", "step"), "bed/ladder/rung"),
        (("ladder",), "bed/ladder/ladder_vertical_bar"),
        (("post", "bedpost", "pillar"), f"{_BED_FRAME}/bed_post"),
        (("slat",), f"{_BED_FRAME}/bed_frame_horizontal_surface/frame_horizontal_surface_bar"),
        (("leg",), f"{_BED_FRAME}/bed_frame_base/regular_leg_base/leg"),
        (("rail", "side", "siderail"), f"{_BED_FRAME}/bed_side_surface/bed_side_surface_horizontal_bar"),
        (("base", "platform", "box", "boxspring", "frame"), f"{_BED_FRAME}/bed_frame_base/surface_base"),
    ),
}

# Words that name the whole object: PartNet files a sofa or a stool under chair, a desk under table.
CATEGORY_WORDS: dict[str, tuple[str, ...]] = {
    "chair": ("chair", "armchair", "sofa", "couch", "settee", "loveseat", "stool", "seat", "bench", "recliner"),
    "table": ("table", "desk", "nightstand", "sidetable", "coffeetable", "console"),
    "bed": ("bed", "bunk", "cot", "daybed", "mattress", "headboard"),
}

_IRREGULAR = {"feet": "foot", "legs": "leg", "shelves": "shelf", "leaves": "leaf", "glasses": "glass"}
_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])")
_NON_ALPHA = re.compile(r"[^a-z]+")


def words(name: str, split_case: bool = True) -> list[str]:
    """The words of a name, lower case and singular: ``'Seat_Cushions.001'`` -> ``['seat', 'cushion']``.
    ``split_case=False`` keeps a run of letters whole (``'GlamVelvetSofa_legs'`` -> ``['glamvelvetsofa', 'leg']``)."""
    spaced = _CAMEL.sub(" ", name) if split_case else name
    out = []
    for word in _NON_ALPHA.split(spaced.lower()):
        if not word:
            continue
        word = _IRREGULAR.get(word, word)
        if len(word) > 3 and word.endswith("es") and word[:-2].endswith(("sh", "ch", "ss", "x")):
            word = word[:-2]
        elif len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
            word = word[:-1]
        out.append(word)
    return out


def _word_set(name: str) -> set[str]:
    """The words and each pair of neighbours run together (``Back Rest`` also gives ``backrest``)."""
    ws = words(name)
    return set(ws) | {a + b for a, b in itertools.pairwise(ws)}


def label_from_name(category: str, name: str) -> str | None:
    """The label path a node, mesh or material name gives, or None.

    A PartNet leaf (``Vocabulary.resolve``) first, then the furniture words above, then a PartNet inner
    node: ``TableTop`` is the top's surface, not the ``tabletop`` node of a ping-pong table.
    """
    vocab = vocabulary(category)
    exact = vocab.resolve(name)
    if exact is not None and vocab.kinds[vocab.id_of(exact) - 1] == "leaf":
        return exact
    found = _word_set(name)
    for rule_words, label in WORD_RULES[category]:
        if found.intersection(rule_words):
            return label
    return exact


def category_from_names(names: list[str]) -> str | None:
    """The category the names of a file point to (``GlamVelvetSofa`` -> chair), if exactly one."""
    found = set().union(*(_word_set(n) for n in names)) if names else set()
    hits = [c for c in CATEGORIES if found.intersection(CATEGORY_WORDS[c])]
    return hits[0] if len(hits) == 1 else None
