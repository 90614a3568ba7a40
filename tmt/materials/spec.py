"""The material library's specification: 600 parameter sets sampled once from a seed and committed.

``make_spec`` samples, per category and family, everything synthesis needs (colours,
scales, roughness); ``write_spec`` stores it as ``data/spec.json`` (sorted keys, floats
rounded to 4 decimals) and ``load_spec`` reads the committed file back. Synthesis only
ever reads the committed JSON, so the library is reproducible byte for byte.
"""

from __future__ import annotations

import colorsys
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "CATEGORIES",
    "CATEGORY_COUNTS",
    "DEFAULT_SEED",
    "SPEC_PATH",
    "MaterialMaps",
    "MaterialSpec",
    "load_spec",
    "make_spec",
    "spec_sha256",
    "write_spec",
]

CATEGORIES = ("leather", "fabric", "wood", "metal", "plastic")
# The paper's collection (supplement, "Datasets"): 76 + 197 + 160 + 103 + 64 = 600.
CATEGORY_COUNTS = {"leather": 76, "fabric": 197, "wood": 160, "metal": 103, "plastic": 64}
DEFAULT_SEED = 20261212
SPEC_PATH = Path(__file__).parent / "data" / "spec.json"


@dataclass(frozen=True)
class MaterialSpec:
    """One material's recipe.

    ``params`` holds the family's parameters; colours are sRGB triples in ``[0, 1]``.
    ``sheen`` (fabric) is ``{"color": linear rgb, "roughness": x}``; ``clearcoat``
    (lacquer, patent, gloss) is ``{"factor": x, "roughness": y}``; both else ``None``.
    """

    id: int
    name: str
    category: str
    family: str
    seed: int
    tile_size_m: float
    params: dict
    sheen: dict | None
    clearcoat: dict | None


@dataclass
class MaterialMaps:
    """Synthesised PBR maps of one material (all tileable, square, same size ``S``).

    Attributes
    ----------
    base_color : (S, S, 3) uint8
        sRGB albedo.
    metallic_roughness : (S, S, 3) uint8
        glTF layout: R unused (255), G roughness, B metalness.
    normal : (S, S, 3) uint8
        Tangent-space normal, OpenGL / glTF convention (+Y up).
    """

    base_color: np.ndarray
    metallic_roughness: np.ndarray
    normal: np.ndarray


# ---------------------------------------------------------------------------------------------
# Sampling helpers


def _hsv(h: float, s: float, v: float) -> list[float]:
    return list(colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1))))


def _jitter(rgb, rng: np.random.Generator, amount: float) -> list[float]:
    """Perturb a colour in HSV (hue by ``amount/4``, saturation and value by ``amount``)."""
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    return _hsv(
        h + rng.normal(0, amount / 4),
        s * (1 + rng.normal(0, amount)),
        v * (1 + rng.normal(0, amount)),
    )


def _scale(rgb, k: float) -> list[float]:
    return [float(np.clip(c * k, 0, 1)) for c in rgb]


def _allocate(total: int, weights: dict[str, float]) -> list[str]:
    """Family label per material: counts proportional to ``weights`` (largest remainder)."""
    names = list(weights)
    w = np.array([weights[n] for n in names], float)
    exact = w / w.sum() * total
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts))[: total - counts.sum()]:
        counts[i] += 1
    return [n for n, c in zip(names, counts) for _ in range(c)]


# ---------------------------------------------------------------------------------------------
# Wood

# sRGB (earlywood / light, latewood / dark) per species; pores: open-grain strength; knots: likelihood.
_WOOD = {
    "oak": ((0.78, 0.62, 0.42), (0.56, 0.40, 0.24), 0.8, 0.1),
    "walnut": ((0.52, 0.37, 0.25), (0.29, 0.19, 0.12), 0.5, 0.05),
    "maple": ((0.90, 0.80, 0.64), (0.80, 0.66, 0.48), 0.05, 0.05),
    "cherry": ((0.74, 0.46, 0.30), (0.55, 0.31, 0.19), 0.1, 0.05),
    "ash": ((0.86, 0.77, 0.62), (0.64, 0.52, 0.37), 0.9, 0.05),
    "pine": ((0.90, 0.76, 0.54), (0.74, 0.52, 0.30), 0.0, 0.8),
    "teak": ((0.70, 0.50, 0.31), (0.50, 0.34, 0.19), 0.4, 0.05),
    "ebony": ((0.22, 0.17, 0.14), (0.09, 0.07, 0.06), 0.1, 0.0),
    "mahogany": ((0.62, 0.33, 0.22), (0.43, 0.21, 0.14), 0.4, 0.0),
    "birch": ((0.88, 0.79, 0.63), (0.78, 0.65, 0.47), 0.05, 0.1),
    "beech": ((0.84, 0.67, 0.51), (0.70, 0.51, 0.37), 0.1, 0.0),
    "wenge": ((0.38, 0.29, 0.22), (0.15, 0.11, 0.08), 0.7, 0.0),
    "zebrano": ((0.86, 0.76, 0.56), (0.42, 0.31, 0.18), 0.3, 0.0),
    "rosewood": ((0.50, 0.27, 0.18), (0.25, 0.13, 0.08), 0.4, 0.0),
}
_WOOD_FAMILIES = {"flatsawn": 4, "quartersawn": 2, "veneer": 2, "knotty": 1, "painted": 1}
_PAINT = [
    (0.92, 0.91, 0.88),
    (0.12, 0.12, 0.13),
    (0.55, 0.62, 0.52),
    (0.20, 0.26, 0.38),
    (0.62, 0.18, 0.15),
    (0.80, 0.72, 0.55),
    (0.45, 0.47, 0.48),
    (0.28, 0.36, 0.30),
]


def _wood(rng: np.random.Generator, family: str) -> tuple[str, float, dict, dict | None]:
    species = str(rng.choice(["pine", "oak", "ash"])) if family == "knotty" else str(rng.choice(list(_WOOD)))
    light, dark, pores, _ = _WOOD[species]
    stain = float(rng.uniform(0.85, 1.08))
    p = {
        "species": species,
        "light": _scale(_jitter(light, rng, 0.06), stain),
        "dark": _scale(_jitter(dark, rng, 0.06), stain),
        "rings": int(rng.integers(6, 22)),  # growth rings across the tile
        "ring_sharpness": float(rng.uniform(1.5, 5.0)),
        "warp": float(rng.uniform(0.15, 0.6)),
        "pores": float(np.clip(pores + rng.normal(0, 0.1), 0, 1)),
        "rays": float(rng.uniform(0.4, 0.9)) if family == "quartersawn" else 0.0,
        "knots": int(rng.integers(1, 4)) if family == "knotty" else 0,
        "strips": int(rng.choice([2, 3, 4])) if family == "veneer" else 1,
        "paint": None,
        "bump": float(rng.uniform(0.004, 0.012)),
    }
    finish = str(rng.choice(["oiled", "satin", "lacquered"], p=[0.35, 0.4, 0.25]))
    if family == "painted":
        p["paint"] = _jitter(_PAINT[int(rng.integers(len(_PAINT)))], rng, 0.08)
        finish = str(rng.choice(["satin", "lacquered"], p=[0.6, 0.4]))
    rough = {"oiled": (0.55, 0.75), "satin": (0.38, 0.55), "lacquered": (0.25, 0.4)}[finish]
    p["finish"] = finish
    p["roughness"] = float(rng.uniform(*rough))
    p["roughness_var"] = float(rng.uniform(0.05, 0.15))
    clearcoat = None
    if finish == "lacquered":
        clearcoat = {"factor": float(rng.uniform(0.6, 1.0)), "roughness": float(rng.uniform(0.03, 0.12))}
    tile = float(rng.uniform(0.3, 0.8))
    return f"{species}_{family}", tile, p, clearcoat


# ---------------------------------------------------------------------------------------------
# Fabric

_FABRIC_FAMILIES = {"plain": 5, "twill": 4, "herringbone": 2, "knit": 3, "boucle": 2, "velvet": 2}


def _fabric_colour(rng: np.random.Generator, family: str) -> list[float]:
    # Upholstery comes from black to off-white and in bright velvets; a world whose fabrics stopped at
    # mid saturation and brightness left a black velvet sofa to leather and an orange one to plastic.
    kind = rng.uniform()
    if kind < 0.3:  # neutrals: black, charcoal, greys, oatmeal, cream, off-white
        return _hsv(rng.uniform(0.05, 0.12), rng.uniform(0.0, 0.18), rng.uniform(0.06, 0.9))
    if kind < 0.45:  # blues (denim, navy, slate)
        return _hsv(rng.uniform(0.55, 0.66), rng.uniform(0.25, 0.7), rng.uniform(0.15, 0.75))
    sat = (0.45, 0.9) if family == "velvet" else (0.25, 0.8)
    return _hsv(rng.uniform(0, 1), rng.uniform(*sat), rng.uniform(0.2, 0.92))


def _fabric(rng: np.random.Generator, family: str) -> tuple[str, float, dict, dict | None]:
    warp = _fabric_colour(rng, family)
    two_tone = rng.uniform() < 0.35
    weft = (
        _fabric_colour(rng, family)
        if two_tone and rng.uniform() < 0.3
        else _scale(_jitter(warp, rng, 0.08), float(rng.uniform(0.75, 1.15)) if two_tone else 1.0)
    )
    threads = int(rng.choice([24, 36, 48, 72]))
    if family == "knit":
        threads = int(rng.choice([12, 16, 24]))
    p = {
        "warp_color": warp,
        "weft_color": weft,
        "threads": threads,  # thread (or stitch) count per tile, divisible by the weave period
        "twill": int(rng.choice([3, 4])),
        "band": int(rng.choice([3, 6])),  # herringbone: columns per zig/zag
        # Yarn of one dye lot: a thread's brightness varies by a few per cent at most. More drew stripes and
        # plaids at render scale that real upholstery does not show, so smooth real fabric read as plastic.
        "thread_var": float(rng.uniform(0.03, 0.12)) * 0.25,
        "fuzz": float(rng.uniform(0.1, 0.5)),
        "slub": float(rng.uniform(0.0, 0.6)) * 0.5 if family == "plain" else 0.0,
        "roughness": float(rng.uniform(0.78, 0.98)),
        "bump": float(rng.uniform(0.004, 0.008)) * (0.5 if family == "velvet" else 1.0),
    }
    pitch = float(rng.uniform(0.0012, 0.003)) * (3.0 if family == "knit" else 1.0)
    tile = float(np.clip(threads * pitch, 0.05, 0.2))
    lin = np.array([c**2.2 for c in warp])
    sheen_col = np.clip(lin * rng.uniform(0.6, 1.4) + rng.uniform(0.02, 0.1), 0, 1)
    sheen = {
        "color": [float(c) for c in sheen_col],
        "roughness": float(rng.uniform(0.25, 0.45) if family == "velvet" else rng.uniform(0.4, 0.8)),
    }
    return family, tile, p, sheen


# ---------------------------------------------------------------------------------------------
# Leather

_LEATHER_FAMILIES = {"smooth": 3, "pebbled": 3, "nappa": 2, "suede": 2, "patent": 1, "distressed": 2}


def _leather_colour(rng: np.random.Generator) -> list[float]:
    kind = rng.uniform()
    if kind < 0.6:  # browns: cognac, tan, chocolate, saddle
        return _hsv(rng.uniform(0.03, 0.09), rng.uniform(0.45, 0.8), rng.uniform(0.18, 0.62))
    if kind < 0.75:  # black / near-black
        return _hsv(rng.uniform(0.0, 0.1), rng.uniform(0.0, 0.3), rng.uniform(0.06, 0.14))
    if kind < 0.85:  # oxblood / burgundy
        return _hsv(rng.uniform(0.97, 1.01), rng.uniform(0.5, 0.8), rng.uniform(0.22, 0.4))
    # dyed: navy, olive, grey, cream
    base = [(0.16, 0.2, 0.3), (0.33, 0.33, 0.22), (0.42, 0.42, 0.42), (0.82, 0.76, 0.64)][
        int(rng.integers(4))
    ]
    return _jitter(base, rng, 0.08)


def _leather(rng: np.random.Generator, family: str) -> tuple[str, float, dict, dict | None]:
    cells = {
        "pebbled": (14, 24),
        "smooth": (28, 48),
        "nappa": (36, 56),
        "distressed": (20, 36),
        "patent": (40, 60),
        "suede": (40, 60),
    }[family]
    rough = {
        "smooth": (0.4, 0.6),
        "pebbled": (0.45, 0.7),
        "nappa": (0.5, 0.7),
        "suede": (0.85, 1.0),
        "patent": (0.08, 0.18),
        "distressed": (0.45, 0.7),
    }[family]
    p = {
        "color": _leather_colour(rng),
        "cells": int(rng.integers(*cells)),
        "grain_depth": float(
            {"pebbled": 1.0, "patent": 0.15, "suede": 0.05}.get(family, 0.5) * rng.uniform(0.7, 1.3)
        ),
        "creases": float(
            rng.uniform(0.3, 1.0) if family in ("distressed", "smooth", "nappa") else rng.uniform(0, 0.3)
        ),
        "mottle": float(rng.uniform(0.15, 0.35) if family == "distressed" else rng.uniform(0.02, 0.1)),
        "roughness": float(rng.uniform(*rough)),
        "bump": float(rng.uniform(0.004, 0.009)),
    }
    clearcoat = None
    if family == "patent" or (family == "smooth" and rng.uniform() < 0.3):
        clearcoat = {"factor": float(rng.uniform(0.5, 1.0)), "roughness": float(rng.uniform(0.03, 0.15))}
    return family, float(rng.uniform(0.15, 0.4)), p, clearcoat


# ---------------------------------------------------------------------------------------------
# Metal

_METAL_FAMILIES = {
    "brushed": 3,
    "polished": 2,
    "powder_coated": 2,
    "anodised": 2,
    "patinated": 1.5,
    "hammered": 1,
    "cast_iron": 0.75,
    "galvanised": 0.75,
}
# Linear-light F0 of common metals, stored as sRGB for the base colour map.
_METALS = {
    "steel": (0.77, 0.78, 0.78),
    "aluminium": (0.91, 0.92, 0.92),
    "chrome": (0.80, 0.80, 0.81),
    "brass": (0.89, 0.78, 0.50),
    "gold": (1.0, 0.84, 0.57),
    "copper": (0.96, 0.74, 0.62),
    "bronze": (0.80, 0.62, 0.45),
    "titanium": (0.76, 0.73, 0.69),
    "nickel": (0.83, 0.80, 0.75),
    "iron": (0.62, 0.62, 0.61),
    "zinc": (0.85, 0.87, 0.89),
}
_ANODISED = [
    (0.75, 0.12, 0.12),
    (0.12, 0.28, 0.72),
    (0.1, 0.1, 0.11),
    (0.85, 0.66, 0.3),
    (0.82, 0.74, 0.62),
    (0.48, 0.32, 0.22),
    (0.42, 0.18, 0.55),
    (0.2, 0.52, 0.3),
]


def _metal(rng: np.random.Generator, family: str) -> tuple[str, float, dict, dict | None]:
    metal = {
        "brushed": ["steel", "aluminium", "brass", "titanium", "nickel", "copper"],
        "polished": ["chrome", "steel", "gold", "brass", "copper", "nickel", "aluminium"],
        "hammered": ["copper", "brass", "steel", "bronze", "iron"],
        "patinated": ["copper", "bronze", "brass"],
        "cast_iron": ["iron"],
        "galvanised": ["zinc"],
        "anodised": ["aluminium"],
        "powder_coated": ["steel"],
    }[family]
    name = str(rng.choice(metal))
    color = _jitter(_METALS[name], rng, 0.03)
    rough = {
        "brushed": (0.25, 0.45),
        "polished": (0.04, 0.14),
        "powder_coated": (0.45, 0.7),
        "anodised": (0.25, 0.5),
        "patinated": (0.3, 0.5),
        "hammered": (0.12, 0.3),
        "cast_iron": (0.55, 0.8),
        "galvanised": (0.2, 0.45),
    }[family]
    if family == "anodised":
        color = _jitter(_ANODISED[int(rng.integers(len(_ANODISED)))], rng, 0.08)
    if family == "powder_coated":
        kind = rng.uniform()
        color = (
            _hsv(0, 0, rng.uniform(0.05, 0.9))
            if kind < 0.55
            else _hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.8), rng.uniform(0.25, 0.8))
        )
        name = "paint"
    p = {
        "metal": name,
        "color": color,
        "roughness": float(rng.uniform(*rough)),
        "brush": float(rng.uniform(0.5, 1.0))
        if family in ("brushed", "anodised") and rng.uniform() < 0.8
        else 0.0,
        "patina": float(rng.uniform(0.3, 0.75)) if family == "patinated" else 0.0,
        "patina_color": _jitter((0.36, 0.62, 0.52), rng, 0.1),
        "dents": int(rng.integers(8, 20)) if family == "hammered" else 0,
        "spangle": int(rng.integers(5, 12)) if family == "galvanised" else 0,
        "bump": float(rng.uniform(0.002, 0.006)),
    }
    return f"{name}_{family}", float(rng.uniform(0.2, 0.5)), p, None


# ---------------------------------------------------------------------------------------------
# Plastic

_PLASTIC_FAMILIES = {"matte": 3, "glossy": 3, "stipple": 3, "speckled": 1}


def _plastic(rng: np.random.Generator, family: str) -> tuple[str, float, dict, dict | None]:
    kind = rng.uniform()
    # Plastic furniture is mostly white, grey or black; with half of the world's plastics in bright colours,
    # a bright smooth region read as plastic more often than as fabric, and orange velvet came back plastic.
    if kind < 0.55:  # white / grey / black
        color = _hsv(
            rng.uniform(0, 1),
            rng.uniform(0, 0.06),
            float(rng.choice([0.08, 0.35, 0.6, 0.93])) * rng.uniform(0.9, 1.05),
        )
    else:  # saturated toy / furniture colours
        color = _hsv(rng.uniform(0, 1), rng.uniform(0.55, 0.95), rng.uniform(0.55, 0.95))
    rough = {"matte": (0.55, 0.8), "glossy": (0.08, 0.2), "stipple": (0.45, 0.7), "speckled": (0.35, 0.6)}[
        family
    ]
    p = {
        "color": color,
        "fleck_color": _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.8), rng.uniform(0.1, 0.95)),
        "flecks": float(rng.uniform(0.05, 0.2)) if family == "speckled" else 0.0,
        "stipple": int(rng.integers(30, 70)) if family == "stipple" else 0,
        "roughness": float(rng.uniform(*rough)),
        "bump": float(rng.uniform(0.002, 0.005)),
    }
    clearcoat = None
    if family == "glossy" and rng.uniform() < 0.6:
        clearcoat = {"factor": float(rng.uniform(0.5, 1.0)), "roughness": float(rng.uniform(0.02, 0.1))}
    return family, float(rng.uniform(0.2, 0.5)), p, clearcoat


_SAMPLERS = {
    "leather": (_LEATHER_FAMILIES, _leather),
    "fabric": (_FABRIC_FAMILIES, _fabric),
    "wood": (_WOOD_FAMILIES, _wood),
    "metal": (_METAL_FAMILIES, _metal),
    "plastic": (_PLASTIC_FAMILIES, _plastic),
}


def _round(x):
    """Round floats (recursively) to 4 decimals so the JSON is stable across platforms."""
    if isinstance(x, float):
        return round(x, 4)
    if isinstance(x, dict):
        return {k: _round(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_round(v) for v in x]
    return x


def make_spec(seed: int = DEFAULT_SEED) -> list[MaterialSpec]:
    """Sample the 600 material specs (ids grouped by category in ``CATEGORIES`` order).

    Returns
    -------
    list of MaterialSpec
        Index equals ``id``; floats already rounded as they are stored.
    """
    rng = np.random.default_rng(seed)
    specs: list[MaterialSpec] = []
    for category in CATEGORIES:
        weights, sampler = _SAMPLERS[category]
        families = _allocate(CATEGORY_COUNTS[category], weights)
        rng.shuffle(families)  # so any prefix of a category mixes families
        for k, family in enumerate(families):
            label, tile, params, extra = sampler(rng, family)
            specs.append(
                MaterialSpec(
                    id=len(specs),
                    name=f"{category}_{k:03d}_{label}",
                    category=category,
                    family=family,
                    seed=int(rng.integers(0, 2**31 - 1)),
                    tile_size_m=_round(tile),
                    params=_round(params),
                    sheen=_round(extra) if category == "fabric" else None,
                    clearcoat=_round(extra) if category != "fabric" else None,
                )
            )
    return specs


def write_spec(specs: list[MaterialSpec], path: str | Path = SPEC_PATH, seed: int = DEFAULT_SEED) -> Path:
    """Write specs as JSON (sorted keys, 4-decimal floats, trailing newline)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"seed": seed, "materials": [_round(asdict(s)) for s in specs]}
    path.write_text(json.dumps(doc, sort_keys=True, indent=1) + "\n")
    return path


def load_spec(path: str | Path = SPEC_PATH) -> list[MaterialSpec]:
    """Read the committed spec file."""
    doc = json.loads(Path(path).read_text())
    return [MaterialSpec(**m) for m in doc["materials"]]


def spec_sha256(path: str | Path = SPEC_PATH) -> str:
    """sha256 (hex) of the committed spec file's bytes: the identity of the library version."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
