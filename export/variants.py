"""A result GLB with a user's material choices made its defaults (``KHR_materials_variants``).

The result carries every part's alternatives as variants, and the web page switches them in the viewer. A
downloaded file should open in any tool (Blender, a game engine, a DCC importer that ignores variants) the
way the user left it, so ``select_variants`` applies the chosen variants in order, as the viewer did: each
maps the primitives it names to its material and leaves the others. Only the JSON chunk changes; the
variants stay, so the file can still be switched.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Sequence

from export.glb import CHUNK_JSON, GLB_MAGIC

VARIANTS = "KHR_materials_variants"
MAX_VARIANTS = 256  # a page sends one per part; this keeps a query string from asking for unbounded work


class UnknownVariant(ValueError):
    """A name that is not one of the file's variants (``.name``; ``.known`` lists them)."""

    def __init__(self, name: str, known: list[str]) -> None:
        super().__init__(f"the result has no variant {name!r}")
        self.name = name
        self.known = known


def _split(glb: bytes) -> tuple[dict, bytes]:
    magic, _version, _length = struct.unpack_from("<4sII", glb, 0)
    json_len, json_type = struct.unpack_from("<II", glb, 12)
    if magic != GLB_MAGIC or json_type != CHUNK_JSON:
        raise ValueError("not a GLB with a JSON chunk first")
    return json.loads(glb[20 : 20 + json_len]), glb[20 + json_len :]  # the BIN chunk, kept byte for byte


def _join(doc: dict, rest: bytes) -> bytes:
    text = json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), CHUNK_JSON) + text + rest
    return GLB_MAGIC + struct.pack("<II", 2, 12 + len(body)) + body


def variant_names(glb: bytes) -> list[str]:
    """The file's variant names, in index order (empty when it has none)."""
    doc, _ = _split(glb)
    return [v.get("name", "") for v in doc.get("extensions", {}).get(VARIANTS, {}).get("variants", [])]


def select_variants(glb: bytes, names: Sequence[str]) -> bytes:
    """``glb`` with the variants ``names``, applied in order, as its primitives' default materials.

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
    doc, rest = _split(glb)
    known = [v.get("name", "") for v in doc.get("extensions", {}).get(VARIANTS, {}).get("variants", [])]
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
    return _join(doc, rest)
