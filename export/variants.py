"""A result GLB with a user's material choices made its defaults (``KHR_materials_variants``).

The result carries every part's alternatives as variants, and the web page switches them in the viewer. A
downloaded file should open in any tool (Blender, a game engine, a DCC importer that ignores variants) the
way the user left it, so ``select_variants`` applies the chosen variants in order, as the viewer did: each
maps the primitives it names to its material and leaves the others. Only the JSON chunk changes; the
variants stay, so the file can still be switched.
"""

from __future__ import annotations

from collections.abc import Sequence

from export.glb import glb_bytes
from tmt.shapes.glb_io import parse_container

VARIANTS = "KHR_materials_variants"
MAX_VARIANTS = 256  # a page sends one per part; this keeps a query string from asking for unbounded work


class UnknownVariant(ValueError):
    """A name that is not one of the file's variants (``.name``; ``.known`` lists them)."""

    def __init__(self, name: str, known: list[str]) -> None:
        super().__init__(f"the result has no variant {name!r}")
        self.name = name
        self.known = known


def _names(doc: dict) -> list[str]:
    return [v.get("name", "") for v in doc.get("extensions", {}).get(VARIANTS, {}).get("variants", [])]


def variant_names(glb: bytes) -> list[str]:
    """The file's variant names, in index order (empty when it has none)."""
    return _names(parse_container("result.glb", glb)[0])


def select_variants(glb: bytes, names: Sequence[str]) -> bytes:
    """``glb`` with the variants ``names``, applied in order, as its primitives' default materials.

    The BIN chunk is written back as it was (already padded, so byte for byte).

    Raises
    ------
    UnknownVariant
        for a name the file does not have (before anything is changed).
    ValueError
        for more than ``MAX_VARIANTS`` names.
    """
    if len(names) > MAX_VARIANTS:
        raise ValueError(f"{len(names)} variants is more than {MAX_VARIANTS}")
    if not names:
        return glb
    doc, binary = parse_container("result.glb", glb)
    known = _names(doc)
    index = {name: k for k, name in enumerate(known)}
    for name in names:
        if name not in index:
            raise UnknownVariant(name, known)
    for name in names:
        k = index[name]
        for mesh in doc.get("meshes", []):
            for prim in mesh.get("primitives", []):
                for mapping in prim.get("extensions", {}).get(VARIANTS, {}).get("mappings", []):
                    if k in mapping.get("variants", []):
                        prim["material"] = mapping["material"]
    return glb_bytes(doc, binary)
