"""The textured result GLB: a part-segmented shape with library PBR materials and ranked alternatives.

Layout (glTF 2.0, one scene):

* a root node named after the shape (``extras = {"category", "family"}``) whose children are the parts:
  node and mesh named after the part, ``extras = {"part_label": label}``, and the input's node world
  matrix when ``Part.transform`` is set (the mesh is then written in that node's local coordinates), in
  the input's own units (``Shape.frame`` undone);
* one triangle primitive per part: POSITION, NORMAL, TANGENT, TEXCOORD_0 in metres (stored as
  ``t = 1 - v`` like :mod:`tmt.shapes.glb_io`), indices;
* one material per distinct library material and tint (chosen or alternative), named after the library
  material, with base colour, metallic-roughness and normal textures (PNG, embedded once each; a tinted
  material has its own base colour map and shares the other two) tiled at the material's physical size
  by ``KHR_texture_transform`` (``scale = 1 / tile_size_m``), ``KHR_materials_sheen`` for fabrics and
  ``KHR_materials_clearcoat`` where the spec has a clear coat, ``extras = {"material_id", "category"}``
  and ``"tint"`` (the linear-RGB gain on the library's base colour, ``tmt.materials.tint``) when tinted;
* ``KHR_materials_variants``: first the rank variants, variant ``k`` being every part's rank-``k``
  material (0 = the chosen one, which is also each primitive's default ``material``); then, with
  ``part_variants``, one variant per part and ranked material, named ``"<part>: <material name>"``
  and mapped on that part's primitive only. Selecting one in a viewer that follows the extension gives
  the default (chosen) materials with that one part changed; ``<model-viewer>`` leaves the primitives a
  variant does not map as they are, so the web page composes one choice per part from them.

Encoded PNGs are kept in a small per-process LRU keyed by material, so a worker that exports many
results re-encodes only materials it has not used recently.
"""

from __future__ import annotations

import io
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from export.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder
from export.tangents import vertex_tangents
from tmt.materials import Library, MaterialSpec
from tmt.materials.tint import Tint, tinted_base_color
from tmt.shapes.model import Part, Shape
from tmt.shapes.primitives import shading_normals
from tmt.shapes.uv import box_project_uv, has_uv

__all__ = [
    "PartMaterials",
    "clear_png_cache",
    "encoded_maps",
    "part_variant_name",
    "textured_glb",
    "write_textured_glb",
]

# REPEAT wrapping (the glTF default, written out for readers that want it explicit) with mipmaps.
SAMPLER = {"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}
PNG_COMPRESS_LEVEL = 1  # zlib level: ~2x faster than the default (6) for ~10 % larger maps
MAP_KINDS = ("base_color", "metallic_roughness", "normal")
PNG_CACHE_SIZE = 128  # materials (3 PNGs each, ~0.25 MB for 256² maps): ~30 MB at most

_png_cache: OrderedDict[tuple[str, int, int], tuple[bytes, bytes, bytes]] = OrderedDict()
_tinted_cache: OrderedDict[tuple, bytes] = OrderedDict()  # tinted base colour maps
_png_lock = threading.Lock()


@dataclass
class PartMaterials:
    """A part's chosen library material and its ranked alternatives (best first), each in its tint."""

    material_id: int
    alternatives: list[int] = field(default_factory=list)
    tints: list[Tint | None] = field(default_factory=list)  # per rank; missing ranks are untinted

    def ranked(self) -> list[int]:
        """``[material_id, *alternatives]``: the material of each variant rank."""
        return [int(self.material_id), *(int(a) for a in self.alternatives)]

    def ranked_keys(self) -> list[tuple[int, Tint | None]]:
        """(material id, tint) of each variant rank: what one glTF material is written for."""
        tints = list(self.tints) + [None] * (len(self.alternatives) + 1 - len(self.tints))
        return [(mid, None if t is None else tuple(float(v) for v in t)) for mid, t in zip(self.ranked(), tints)]


# ---------------------------------------------------------------------------------------------- images


def _png(image: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def _cached_pngs(library: Library, material_id: int) -> tuple[bytes, bytes, bytes] | None:
    """The library's own disk-cache PNGs of a material (base, mr, normal), if it has them all.

    Reading them is ~100x cheaper than decoding and re-encoding; a partial cache falls back to encoding.
    """
    try:
        paths = library.map_paths(material_id)
        if len(paths) != 3:
            return None
        data = tuple(Path(p).read_bytes() for p in paths)
    except OSError:
        return None
    if not all(d.startswith(b"\x89PNG\r\n\x1a\n") for d in data):
        return None
    return data  # type: ignore[return-value]


def encoded_maps(library: Library, material_id: int) -> tuple[bytes, bytes, bytes]:
    """PNG bytes of a material's base colour, metallic-roughness and normal maps (LRU cached).

    The bytes are the library's disk-cache files when present (synthesising them on a miss), else the
    maps encoded at ``PNG_COMPRESS_LEVEL``. The key includes the library's spec hash and map size, so
    two libraries never share entries.
    """
    mid = int(material_id)
    key = (library.spec_sha, library.map_size, mid)
    with _png_lock:
        hit = _png_cache.get(key)
        if hit is not None:
            _png_cache.move_to_end(key)
            return hit
    pngs = _cached_pngs(library, mid)
    if pngs is None:
        maps = library.maps(mid)  # synthesises and fills the disk cache on a miss
        pngs = _cached_pngs(library, mid) or (
            _png(maps.base_color),
            _png(maps.metallic_roughness),
            _png(maps.normal),
        )
    with _png_lock:
        _png_cache[key] = pngs
        _png_cache.move_to_end(key)
        while len(_png_cache) > PNG_CACHE_SIZE:
            _png_cache.popitem(last=False)
    return pngs


def tinted_png(library: Library, material_id: int, tint: Tint) -> bytes:
    """PNG bytes of a material's base colour map in ``tint`` (LRU cached with the library's maps)."""
    key = (library.spec_sha, library.map_size, int(material_id), tuple(tint))
    with _png_lock:
        hit = _tinted_cache.get(key)
        if hit is not None:
            _tinted_cache.move_to_end(key)
            return hit
    data = _png(tinted_base_color(library.maps(int(material_id)).base_color, tint))
    with _png_lock:
        _tinted_cache[key] = data
        while len(_tinted_cache) > PNG_CACHE_SIZE:
            _tinted_cache.popitem(last=False)
    return data


def clear_png_cache() -> None:
    """Forget every cached PNG (tests, or a worker that swaps libraries)."""
    with _png_lock:
        _png_cache.clear()
        _tinted_cache.clear()


# ---------------------------------------------------------------------------------------------- materials


def _texture_info(texture: int, scale: float) -> dict[str, Any]:
    return {"index": texture, "extensions": {"KHR_texture_transform": {"scale": [scale, scale]}}}


def _material(
    spec: MaterialSpec, textures: tuple[int, int, int], tint: Tint | None = None
) -> tuple[dict[str, Any], set[str]]:
    """The glTF material of ``spec`` and the extensions it uses."""
    scale = 1.0 / float(spec.tile_size_m)
    base, mr, normal = textures
    mat: dict[str, Any] = {
        "name": spec.name,
        "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
            "baseColorTexture": _texture_info(base, scale),
            "metallicFactor": 1.0,
            "roughnessFactor": 1.0,
            "metallicRoughnessTexture": _texture_info(mr, scale),
        },
        "normalTexture": _texture_info(normal, scale),
        "extras": {"material_id": int(spec.id), "category": spec.category, **({"tint": list(tint)} if tint else {})},
    }
    used = {"KHR_texture_transform"}
    ext: dict[str, Any] = {}
    if spec.sheen:
        ext["KHR_materials_sheen"] = {
            "sheenColorFactor": [float(c) for c in spec.sheen["color"]],
            "sheenRoughnessFactor": float(spec.sheen["roughness"]),
        }
    if spec.clearcoat:
        ext["KHR_materials_clearcoat"] = {
            "clearcoatFactor": float(spec.clearcoat["factor"]),
            "clearcoatRoughnessFactor": float(spec.clearcoat["roughness"]),
        }
    if ext:
        mat["extensions"] = ext
        used |= set(ext)
    return mat, used


def _add_materials(b: GlbBuilder, library: Library, keys: list[tuple]) -> tuple[dict[tuple, int], set[str]]:
    """Add one material per (id, tint), a library material's images once and a tint's base colour once;
    return {(material id, tint): glTF index}, extensions."""
    sampler = b.add_sampler(SAMPLER)
    textures: dict[tuple, int] = {}  # (material id, map kind, tint) -> texture index
    index, used = {}, set()
    for mid, tint in keys:
        spec = library.specs[mid]
        pngs = dict(zip(MAP_KINDS, encoded_maps(library, mid)))
        if tint is not None and (mid, "base_color", tint) not in textures:
            pngs["base_color"] = tinted_png(library, mid, tint)
        for kind in MAP_KINDS:
            key = (mid, kind, tint if kind == "base_color" else None)
            if key not in textures:
                name = f"{spec.name}_{kind}" + ("_tinted" if key[2] else "")
                textures[key] = b.add_texture(b.add_image(pngs[kind], "image/png", name=name), sampler)
        base, mr, normal = (textures[(mid, kind, tint if kind == "base_color" else None)] for kind in MAP_KINDS)
        mat, ext = _material(spec, (base, mr, normal), tint)
        index[(mid, tint)] = b.add_material(mat)
        used |= ext
    return index, used


# ---------------------------------------------------------------------------------------------- geometry


def _node_matrix(transform: np.ndarray | None) -> np.ndarray | None:
    """``transform`` if it is a usable glTF node matrix (finite, affine, T*R*S, invertible), else None.

    glTF requires a node matrix to decompose into translation, rotation and scale; a world matrix
    composed from a sheared hierarchy does not, and such a part is written in world coordinates instead.
    """
    if transform is None:
        return None
    m = np.asarray(transform, dtype=np.float64)
    # allclose, not equal: a matrix that went through Shape.frame and back may be off by an ulp
    if m.shape != (4, 4) or not np.isfinite(m).all() or np.allclose(m, np.eye(4), rtol=0, atol=1e-12):
        return None
    if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0)):
        return None
    a = m[:3, :3]
    gram = a.T @ a  # diagonal (the squared scales) exactly when a = R @ S
    scale2 = np.diag(gram)
    if scale2.min() <= 1e-12 * max(scale2.max(), 1e-300):
        return None
    off = gram - np.diag(scale2)
    if np.abs(off).max() > 1e-6 * scale2.max():
        return None
    return m


def _primitive_arrays(
    part: Part, matrix: np.ndarray | None, frame: np.ndarray | None
) -> dict[str, np.ndarray]:
    """float32/uint arrays of a part's primitive, in the node's local frame when ``matrix`` is set.

    ``matrix`` is the node's matrix in the input's units and ``frame`` the shape's (file to metres), so
    the written vertices are the mesh taken back through both.
    """
    mesh = part.mesh if has_uv(part.mesh) else box_project_uv(part.mesh)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) == 0:
        raise ValueError(f"part {part.name!r} has no faces")
    normals = shading_normals(mesh)  # in world space, where crease angles are meant
    uv = np.asarray(mesh.visual.uv, dtype=np.float64)
    to_mesh = None if matrix is None and frame is None else _compose(frame, matrix)  # written -> mesh
    if to_mesh is not None:
        inv = np.linalg.inv(to_mesh)
        verts = verts @ inv[:3, :3].T + inv[:3, 3]
        normals = normals @ to_mesh[:3, :3]  # covectors: n_local = A^T n_world
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    if matrix is not None and np.linalg.det(matrix[:3, :3]) < 0:  # the reader flipped a mirroring node
        faces = faces[:, ::-1]
    tangents = vertex_tangents(verts, faces, uv, normals)
    n32 = normals.astype(np.float32)
    n32 /= np.linalg.norm(n32, axis=1, keepdims=True)  # unit after the float32 cast
    t32 = tangents.astype(np.float32)
    t32[:, :3] /= np.linalg.norm(t32[:, :3], axis=1, keepdims=True)
    tex = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float32)
    # uint16 when it fits; 65535 is the primitive-restart value, so it must stay unused
    itype = np.uint16 if len(verts) < 65535 else np.uint32
    return {
        "POSITION": verts.astype(np.float32),
        "NORMAL": n32,
        "TANGENT": t32,
        "TEXCOORD_0": tex,
        "indices": faces.astype(itype).ravel(),
    }


def _compose(frame: np.ndarray | None, matrix: np.ndarray | None) -> np.ndarray:
    """``frame @ matrix``, either one possibly None (the identity)."""
    out = np.eye(4) if frame is None else np.asarray(frame, dtype=np.float64)
    return out if matrix is None else out @ matrix


def _mappings(ranked: list[tuple], index: dict[tuple, int], own: list[int] | None = None) -> list[dict[str, Any]]:
    """KHR_materials_variants mappings: one per distinct material, listing the variants that use it.

    ``ranked[k]`` is mapped to rank variant ``k`` and, when ``own`` is given, to this part's own
    variant ``own[k]`` too.
    """
    by_material: dict[int, list[int]] = {}
    for rank, mid in enumerate(ranked):
        by_material.setdefault(index[mid], []).append(rank)
        if own is not None and own[rank] not in by_material[index[mid]]:
            by_material[index[mid]].append(own[rank])
    return [{"material": m, "variants": variants} for m, variants in by_material.items()]


def part_variant_name(part_name: str, material_name: str) -> str:
    """The name of the variant that gives one part one material (the web page builds the same)."""
    return f"{part_name}: {material_name}"


def _part_variants(
    shape: Shape, ranked: list[list[tuple]], library: Library, first: int
) -> tuple[list[str], list[list[int]]]:
    """Names of the per-part variants and, per part, the variant index of each ranked material (a
    material ranked twice for one part has one variant)."""
    names: list[str] = []
    own: list[list[int]] = []
    for part, ranks in zip(shape.parts, ranked):
        index: dict[tuple, int] = {}
        for key in ranks:
            if key not in index:
                index[key] = first + len(names)
                names.append(part_variant_name(part.name, library.specs[key[0]].name))
        own.append([index[key] for key in ranks])
    return names, own


# ---------------------------------------------------------------------------------------------- writing


class _Builder(GlbBuilder):
    """GlbBuilder with root-level ``extensions`` (for KHR_materials_variants' variant list)."""

    def __init__(self) -> None:
        super().__init__()
        self.root_extensions: dict[str, Any] = {}

    def to_json(self) -> dict[str, Any]:
        doc = super().to_json()
        if self.root_extensions:
            doc["extensions"] = self.root_extensions
        return doc


def _check(shape: Shape, materials: Sequence[PartMaterials], library: Library) -> list[list[tuple]]:
    if len(materials) != len(shape.parts):
        raise ValueError(f"{len(materials)} material entries for {len(shape.parts)} parts")
    ranked = [m.ranked_keys() for m in materials]
    bad = sorted({i for r in ranked for i, _ in r if not 0 <= i < len(library.specs)})
    if bad:
        raise ValueError(f"material ids {bad} are not in the library (0..{len(library.specs) - 1})")
    return ranked


def textured_glb(
    shape: Shape,
    materials: Sequence[PartMaterials],
    library: Library,
    *,
    variant_names: Sequence[str] | None = None,
    part_variants: bool = True,
) -> bytes:
    """The GLB bytes of ``shape`` with its parts' library materials and variants (deterministic).

    Parameters
    ----------
    shape : Shape
        Parts in world coordinates; ``Part.transform`` (4, 4) float64, when set, is kept as the node matrix,
        and ``Shape.frame``, when set, is undone (the output is in the input file's units).
    materials : one PartMaterials per part, in ``shape.parts`` order
    library : Library
        Source of specs and maps (``library.specs[i]``, ``library.maps(i)``).
    variant_names : names of the variants by rank; default ``"best", "alternative 1", ...``.
        Needs at least as many names as the longest ranking; extra names are ignored.
    part_variants : also write one variant per part and ranked material (``"<part>: <material name>"``,
        after the rank variants), so that a viewer can change one part at a time.

    Raises
    ------
    ValueError
        on a materials/parts count mismatch, an unknown material id, too few variant names or a part
        without faces.
    """
    ranked = _check(shape, materials, library)
    n_ranks = max((len(r) for r in ranked), default=1)
    default = ["best", *(f"alternative {k}" for k in range(1, n_ranks))]
    names = default if variant_names is None else list(variant_names)
    if len(names) < n_ranks:
        raise ValueError(f"{len(names)} variant names for {n_ranks} ranks")

    names = [str(n) for n in names[:n_ranks]]
    own: list[list[int]] | None = None
    if part_variants:
        extra, own = _part_variants(shape, ranked, library, len(names))
        names += extra
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"variant names must be unique; repeated: {repeated}")

    b = _Builder()
    used_keys = list(dict.fromkeys(key for r in ranked for key in r))  # first-use order: deterministic
    index, used = _add_materials(b, library, used_keys)
    children = []
    unframe = None if shape.frame is None else np.linalg.inv(shape.frame)  # the parts' metres -> the file's
    for k, (part, ranks) in enumerate(zip(shape.parts, ranked)):
        in_file = part.transform if unframe is None or part.transform is None else unframe @ part.transform
        matrix = _node_matrix(in_file)
        arrays = _primitive_arrays(part, matrix, shape.frame)
        attrs = {
            key: b.add_accessor(arrays[key], target=ARRAY_BUFFER, bounds=key == "POSITION")
            for key in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0")
        }
        prim = {
            "attributes": attrs,
            "indices": b.add_accessor(arrays["indices"], target=ELEMENT_ARRAY_BUFFER),
            "mode": 4,
            "material": index[ranks[0]],
            "extensions": {
                "KHR_materials_variants": {
                    "mappings": _mappings(ranks, index, None if own is None else own[k])
                }
            },
        }
        mesh = b.add_mesh(part.name, [prim])
        children.append(
            b.add_node(
                part.name,
                mesh=mesh,
                extras={"part_label": part.label},
                matrix=None if matrix is None else matrix.T.ravel(),  # glTF is column-major
            )
        )
    root = b.add_node(
        shape.name, children=children, extras={"category": shape.category, "family": shape.family}
    )
    b.add_scene([root], name=shape.name)
    b.root_extensions["KHR_materials_variants"] = {"variants": [{"name": n} for n in names]}
    for ext in used | {"KHR_materials_variants"}:
        b.use_extension(ext)
    return b.to_bytes()


def write_textured_glb(
    shape: Shape,
    materials: Sequence[PartMaterials],
    library: Library,
    path: str | Path | None = None,
    *,
    variant_names: Sequence[str] | None = None,
    part_variants: bool = True,
) -> bytes:
    """Write :func:`textured_glb` of the arguments to ``path`` (skipped when None); return the bytes."""
    data = textured_glb(shape, materials, library, variant_names=variant_names, part_variants=part_variants)
    if path is not None:
        Path(path).write_bytes(data)
    return data
