"""Part-segmented shapes as binary glTF: writing ours, and reading (possibly hostile) user files.

Written layout: one scene with a root node named after the shape (``extras = {"category", "family"}``)
whose children are the parts, one node and one mesh per part, both named after the part, with
``extras = {"part_label": <full PartNet path>}``. Attributes are POSITION, NORMAL and TEXCOORD_0 (metric
UVs; stored as glTF ``t = 1 - v`` like trimesh does, so ``v`` points up in both).

Reading accepts any GLB whose nodes carry meshes, with Draco or meshopt compressed and quantised geometry
(``tmt.shapes.gltf_decode``) and in metres, centimetres or millimetres (``tmt.shapes.units``: parts are read
in metres, ``Shape.frame`` records the scale). Error codes (``InputError.code``):

``shape_unreadable``     the path is missing or not a readable file
``shape_empty``          zero bytes, or meshes without a single triangle
``shape_corrupt``        bad magic/version/length, broken chunks, bad JSON, out-of-range indices/offsets
``shape_unsupported``    an extension in ``extensionsRequired`` that the reader cannot honour (named)
``shape_decode_failed``  Draco or meshopt data that does not decode (the primitive or view is named)
``shape_external_uri``   a buffer or image points outside the file (never fetched)
``shape_too_many_faces`` more triangles than ``max_faces`` (counted from accessors before decoding)
``shape_non_finite``     NaN or infinite positions or node transforms
``shape_no_parts``       no node of the scene instantiates a mesh
``shape_too_many_nodes`` more than ``MAX_NODES`` nodes (checked before the graph is walked)
``shape_graph_too_deep`` a node more than ``MAX_DEPTH`` levels below its scene root
``shape_unknown_category`` no category given, and none found in labels, root extras, names or geometry

``check_glb`` runs every check that the header and the JSON answer (all of the above but NaN positions,
out-of-range index values, data that does not decode and the category) without decoding geometry, so the
API can refuse a bad file at submission; ``read_glb`` runs the same checks first.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from trimesh.visual import TextureVisuals

from export.glb import (
    ARRAY_BUFFER,
    CHUNK_BIN,
    CHUNK_JSON,
    COMPONENT_DTYPES,
    ELEMENT_ARRAY_BUFFER,
    GLB_MAGIC,
    TYPE_SIZES,
    GlbBuilder,
)
from tmt.errors import InputError
from tmt.labels import CATEGORIES, infer_category, vocabulary
from tmt.labels.names import category_from_names, label_from_name
from tmt.shapes import gltf_decode, units
from tmt.shapes.labelling.labeller import GeometryLabels, PartLabeller
from tmt.shapes.model import Part, Shape
from tmt.shapes.primitives import shading_normals
from tmt.shapes.up_axis import UP_AXES, detect_up
from tmt.shapes.uv import box_project_uv, has_uv

DEFAULT_MATERIAL = {
    "name": "default_grey",
    "pbrMetallicRoughness": {
        "baseColorFactor": [0.8, 0.8, 0.8, 1.0],
        "metallicFactor": 0.0,
        "roughnessFactor": 0.8,
    },
}
# Far above what a furniture model needs (PartNet shapes have tens of parts, CAD exports thousands of
# nodes, DCC hierarchies a few tens of levels), low enough that walking the graph stays cheap.
MAX_NODES = 10_000
MAX_DEPTH = 128
# Below this the part labeller is guessing between categories: ask the caller instead.
MIN_CATEGORY_PROBABILITY = 0.6


# ---------------------------------------------------------------------------------------------- writing


def add_part_mesh(builder: GlbBuilder, name: str, mesh: trimesh.Trimesh, material: int | None) -> int:
    """Add ``mesh`` as a one-primitive glTF mesh (POSITION, NORMAL, TEXCOORD_0 if any, indices)."""
    verts = np.asarray(mesh.vertices, dtype=np.float32)
    normals = shading_normals(mesh).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)  # unit after the float32 cast
    attrs = {
        "POSITION": builder.add_accessor(verts, target=ARRAY_BUFFER, bounds=True),
        "NORMAL": builder.add_accessor(normals, target=ARRAY_BUFFER),
    }
    if has_uv(mesh):
        uv = np.asarray(mesh.visual.uv, dtype=np.float64).copy()
        uv[:, 1] = 1.0 - uv[:, 1]
        attrs["TEXCOORD_0"] = builder.add_accessor(uv.astype(np.float32), target=ARRAY_BUFFER)
    # uint16 when it fits; 65535 is the primitive-restart value, so it must stay unused
    itype = np.uint16 if len(verts) < 65535 else np.uint32
    indices = builder.add_accessor(np.asarray(mesh.faces).astype(itype).ravel(), target=ELEMENT_ARRAY_BUFFER)
    prim: dict[str, Any] = {"attributes": attrs, "indices": indices, "mode": 4}
    if material is not None:
        prim["material"] = material
    return builder.add_mesh(name, [prim])


def shape_to_glb(shape: Shape) -> bytes:
    """The GLB bytes of ``shape`` (deterministic)."""
    b = GlbBuilder()
    material = b.add_material(DEFAULT_MATERIAL)
    children = []
    for part in shape.parts:
        mesh = add_part_mesh(b, part.name, part.mesh, material)
        children.append(b.add_node(part.name, mesh=mesh, extras={"part_label": part.label}))
    root = b.add_node(
        shape.name, children=children, extras={"category": shape.category, "family": shape.family}
    )
    b.add_scene([root], name=shape.name)
    return b.to_bytes()


def write_glb(shape: Shape, path: str | Path | None) -> bytes:
    """Write ``shape`` to ``path`` as GLB (skipped when ``path`` is None) and return the bytes."""
    data = shape_to_glb(shape)
    if path is not None:
        Path(path).write_bytes(data)
    return data


# ---------------------------------------------------------------------------------------------- reading


class _Doc:
    """A parsed GLB: JSON document and its decoded buffers, with checked accessor reads."""

    def __init__(self, src: str, doc: dict[str, Any], bin_chunk: bytes | None) -> None:
        self.src = src
        self.doc = doc
        self.buffers = [self._buffer(i, b, bin_chunk) for i, b in enumerate(self.list("buffers"))]
        self.decoded_views: dict[int, bytes] = {}  # meshopt views, decoded once
        self.decoded: dict[int, np.ndarray] = {}  # accessors of the Draco primitives decoded so far
        self.frame: np.ndarray | None = None  # see units.metric_frame

    def fail(self, code: str, message: str) -> InputError:
        return InputError(self.src, code, message)

    def list(self, key: str) -> list[Any]:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise self.fail("shape_corrupt", f"'{key}' is not an array")
        return value

    def item(self, key: str, index: Any) -> dict[str, Any]:
        items = self.list(key)
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
            raise self.fail("shape_corrupt", f"{key}[{index!r}] does not exist")
        if not isinstance(items[index], dict):
            raise self.fail("shape_corrupt", f"{key}[{index}] is not an object")
        return items[index]

    def _buffer(self, i: int, buf: dict[str, Any], bin_chunk: bytes | None) -> bytes:
        length = int(buf.get("byteLength", 0))
        uri = buf.get("uri")
        if uri is not None:
            data = _data_uri(self, uri, f"buffers[{i}]")
        elif i == 0 and bin_chunk is not None:
            data = bin_chunk
        elif gltf_decode.is_fallback_buffer(buf):
            return b""  # only meshopt views refer to it, and they read their compressed data elsewhere
        else:
            raise self.fail("shape_corrupt", f"buffers[{i}] has no data (no BIN chunk)")
        if length > len(data) or length < 0:
            raise self.fail("shape_corrupt", f"buffers[{i}] declares {length} bytes but holds {len(data)}")
        return data[:length]

    def view(self, index: Any, decode: bool = True) -> tuple[bytes, int, int, int | None]:
        """``(buffer, offset, length, stride)`` of a buffer view (with ``decode`` False, maybe no buffer)."""
        view = self.item("bufferViews", index)
        meshopt = gltf_decode.meshopt_extension(view)
        if meshopt is not None:
            return gltf_decode.meshopt_view(self, index, view, *meshopt, decode)
        buf_i = view["buffer"]
        if not isinstance(buf_i, int) or not 0 <= buf_i < len(self.buffers):
            raise self.fail("shape_corrupt", f"bufferViews[{index}] refers to a missing buffer")
        off, length = int(view.get("byteOffset", 0)), int(view["byteLength"])
        stride = view.get("byteStride")
        buf = self.buffers[buf_i]
        if off < 0 or length < 0 or off + length > len(buf):
            raise self.fail("shape_corrupt", f"bufferViews[{index}] lies outside its buffer")
        return buf, off, length, None if stride is None else int(stride)

    def _raw(
        self,
        view_i: Any,
        offset: int,
        count: int,
        dtype: np.dtype,
        width: int,
        what: str,
        decode: bool = True,
    ) -> np.ndarray | None:
        """The (count, width) array an accessor reads; with ``decode`` False only its bounds are checked."""
        buf, voff, vlen, stride = self.view(view_i, decode)
        elem = dtype.itemsize * width
        stride = stride or elem
        if offset < 0 or stride < elem or (count and offset + stride * (count - 1) + elem > vlen):
            raise self.fail("shape_corrupt", f"{what} reads past the end of its buffer view")
        if not decode:
            return None
        if count == 0:
            return np.zeros((0, width), dtype)
        arr = np.ndarray(
            (count, width),
            dtype=dtype.newbyteorder("<"),
            buffer=buf,
            offset=voff + offset,
            strides=(stride, dtype.itemsize),
        )
        return arr.copy()

    def accessor(self, index: Any, decode: bool = True) -> np.ndarray:
        """Decode accessor ``index`` to a (count, width) array (float64 if normalized).

        With ``decode`` False only its type and the bounds of what it reads are checked (nothing is
        copied; returns an empty array).
        """
        acc = self.item("accessors", index)
        dtype, width = self.accessor_layout(index)
        count = int(acc["count"])
        arr = None
        if index in self.decoded:
            arr = self.decoded[index] if decode else None
        elif "bufferView" in acc:
            arr = self._raw(
                acc["bufferView"],
                int(acc.get("byteOffset", 0)),
                count,
                dtype,
                width,
                f"accessors[{index}]",
                decode,
            )
        elif decode:
            arr = np.zeros((count, width), dtype)
        sparse = acc.get("sparse")
        if isinstance(sparse, dict):
            n = int(sparse["count"])
            ind, val = sparse["indices"], sparse["values"]
            if ind["componentType"] not in COMPONENT_DTYPES:
                raise self.fail("shape_corrupt", f"accessors[{index}] has invalid sparse indices")
            where = f"accessors[{index}].sparse"
            idx_type = COMPONENT_DTYPES[ind["componentType"]]
            idx = self._raw(ind["bufferView"], int(ind.get("byteOffset", 0)), n, idx_type, 1, where, decode)
            vals = self._raw(val["bufferView"], int(val.get("byteOffset", 0)), n, dtype, width, where, decode)
            if idx is None or vals is None or arr is None:
                return np.zeros((0, width), dtype)
            idx = idx[:, 0]
            if n and (idx.astype(np.int64).max() >= count or idx.astype(np.int64).min() < 0):
                raise self.fail("shape_corrupt", f"accessors[{index}] sparse index out of range")
            arr[idx.astype(np.int64)] = vals
        if arr is None:
            return np.zeros((0, width), dtype)
        if acc.get("normalized") and dtype.kind in "iu":
            info = np.iinfo(dtype)
            return np.maximum(arr / float(info.max), -1.0)
        return arr

    def accessor_layout(self, index: Any) -> tuple[np.dtype, int]:
        """(component dtype, components per element) of accessor ``index``."""
        acc = self.item("accessors", index)
        ctype, atype, count = acc["componentType"], acc["type"], int(acc["count"])
        if ctype not in COMPONENT_DTYPES or atype not in TYPE_SIZES or count < 0:
            raise self.fail("shape_corrupt", f"accessors[{index}] has an invalid type")
        return COMPONENT_DTYPES[ctype], TYPE_SIZES[atype]

    def accessor_count(self, index: Any) -> int:
        return int(self.item("accessors", index)["count"])


def _data_uri(doc: _Doc, uri: Any, what: str) -> bytes:
    """Decode a base64 ``data:`` URI; anything else is an external reference we refuse to follow."""
    if not isinstance(uri, str) or not uri.startswith("data:"):
        raise doc.fail(
            "shape_external_uri",
            f"{what} refers to an external file ({str(uri)[:80]!r}); embed all data in the GLB",
        )
    head, _, payload = uri.partition(",")
    if not head.endswith(";base64"):
        raise doc.fail("shape_corrupt", f"{what} has a data URI that is not base64")
    try:
        return base64.b64decode(payload, validate=True)
    except ValueError as err:
        raise doc.fail("shape_corrupt", f"{what} has an invalid base64 data URI") from err


def parse_container(src: str, data: bytes) -> tuple[dict[str, Any], bytes | None]:
    """Check the GLB header and chunks; return the JSON document and the BIN chunk (or None)."""

    def corrupt(msg: str) -> InputError:
        return InputError(src, "shape_corrupt", msg)

    if len(data) < 12:
        raise corrupt(f"truncated: {len(data)} bytes is shorter than a GLB header")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise corrupt("not a binary glTF file (bad magic; expected 'glTF')")
    if version != 2:
        raise corrupt(f"unsupported GLB version {version} (expected 2)")
    if length != len(data):
        raise corrupt(f"header declares {length} bytes but the file has {len(data)} (truncated or padded)")
    chunks: list[tuple[int, bytes]] = []
    off = 12
    while off < length:
        if off + 8 > length:
            raise corrupt("truncated chunk header")
        clen, ctype = struct.unpack_from("<II", data, off)
        if off + 8 + clen > length:
            raise corrupt("chunk extends past the end of the file")
        chunks.append((ctype, data[off + 8 : off + 8 + clen]))
        off += 8 + clen  # chunk lengths are multiples of 4 by the spec
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise corrupt("the first chunk is not JSON")
    try:
        doc = json.loads(chunks[0][1].decode("utf-8").rstrip(" \t\r\n\x00"))
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        raise corrupt(f"invalid JSON chunk: {err}") from err
    if not isinstance(doc, dict):
        raise corrupt("the JSON chunk is not an object")
    asset = doc.get("asset")
    if not isinstance(asset, dict) or not str(asset.get("version", "")).startswith("2"):
        raise corrupt("missing asset.version 2.x")
    bin_chunk = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN else None
    return doc, bin_chunk


def _node_matrix(d: _Doc, node: dict[str, Any], i: int) -> np.ndarray:
    if "matrix" in node:
        m = np.asarray(node["matrix"], dtype=np.float64)
        if m.shape != (16,):
            raise d.fail("shape_corrupt", f"nodes[{i}].matrix is not 16 numbers")
        m = m.reshape(4, 4).T  # glTF is column-major
    else:
        t = np.asarray(node.get("translation", (0, 0, 0)), dtype=np.float64)
        q = np.asarray(node.get("rotation", (0, 0, 0, 1)), dtype=np.float64)
        s = np.asarray(node.get("scale", (1, 1, 1)), dtype=np.float64)
        if t.shape != (3,) or q.shape != (4,) or s.shape != (3,):
            raise d.fail("shape_corrupt", f"nodes[{i}] has a malformed translation/rotation/scale")
        # Most part nodes carry no rotation: skip the quaternion (it was most of an upload check's time).
        m = trimesh.transformations.quaternion_matrix(q[[3, 0, 1, 2]]) if "rotation" in node else np.eye(4)
        m[:3, :3] = m[:3, :3] * s[None, :]
        m[:3, 3] = t
    if not np.isfinite(m).all():
        raise d.fail("shape_non_finite", f"nodes[{i}] has a non-finite transform")
    return m


def _mesh_nodes(d: _Doc) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) of every mesh-carrying node of the default scene, depth first."""
    nodes = d.list("nodes")
    scenes = d.list("scenes")
    if scenes:
        scene = d.item("scenes", d.doc.get("scene", 0))
        roots = list(scene.get("nodes", []))
    else:
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    if len(nodes) > MAX_NODES:
        raise d.fail("shape_too_many_nodes", f"{len(nodes)} nodes is more than the limit of {MAX_NODES}")
    out, seen = [], set()
    stack = [(r, np.eye(4), 0) for r in reversed(roots)]
    while stack:
        i, parent, depth = stack.pop()
        node = d.item("nodes", i)
        if i in seen:
            raise d.fail("shape_corrupt", f"nodes[{i}] is reached twice (a cycle or several parents)")
        if depth > MAX_DEPTH:
            raise d.fail("shape_graph_too_deep", f"nodes[{i}] lies more than {MAX_DEPTH} levels deep")
        seen.add(i)
        world = parent @ _node_matrix(d, node, i)
        if "mesh" in node:
            d.item("meshes", node["mesh"])
            out.append((i, world))
        stack.extend((c, world, depth + 1) for c in reversed(list(node.get("children", []))))
    return out


def _triangle_count(d: _Doc, prim: dict[str, Any]) -> int:
    mode = prim.get("mode", 4)
    if mode not in (4, 5, 6):
        return 0  # points and lines carry no surface
    n = (
        d.accessor_count(prim["indices"])
        if "indices" in prim
        else d.accessor_count(prim["attributes"]["POSITION"])
    )
    return n // 3 if mode == 4 else max(n - 2, 0)


def _primitive(d: _Doc, prim: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices (n,3), faces (m,3), uv (n,2) or None) of one triangle primitive."""
    d.decoded.update(gltf_decode.draco_accessors(d, prim, where))
    pos = d.accessor(prim["attributes"]["POSITION"]).astype(np.float64)
    if pos.shape[1] != 3:
        raise d.fail("shape_corrupt", f"{where}: POSITION is not VEC3")
    if not np.isfinite(pos).all():
        raise d.fail("shape_non_finite", f"{where}: vertex positions contain NaN or infinity")
    if "indices" in prim:
        idx = d.accessor(prim["indices"])
        if idx.shape[1] != 1 or idx.dtype.kind not in "iu":
            raise d.fail("shape_corrupt", f"{where}: indices are not integer scalars")
        idx = idx[:, 0].astype(np.int64)
    else:
        idx = np.arange(len(pos))
    if len(idx) and (idx.min() < 0 or idx.max() >= len(pos)):
        raise d.fail("shape_corrupt", f"{where}: an index points past the {len(pos)} vertices")
    mode = prim.get("mode", 4)
    if mode == 4:
        faces = idx[: len(idx) // 3 * 3].reshape(-1, 3)
    elif mode == 5:  # strip: every other triangle is flipped to keep the winding
        k = np.arange(max(len(idx) - 2, 0))
        faces = np.column_stack([idx[k], idx[k + 1 + k % 2], idx[k + 2 - k % 2]])
    else:  # fan
        k = np.arange(1, max(len(idx) - 1, 1))
        faces = np.column_stack([np.full(len(k), idx[0] if len(idx) else 0), idx[k], idx[k + 1]])
    uv = None
    if "TEXCOORD_0" in prim["attributes"]:
        t = d.accessor(prim["attributes"]["TEXCOORD_0"]).astype(np.float64)
        if t.shape == (len(pos), 2) and np.isfinite(t).all():
            uv = np.column_stack([t[:, 0], 1.0 - t[:, 1]])
    return pos, faces.reshape(-1, 3), uv


def _node_primitives(d: _Doc, node_i: int, world: np.ndarray) -> list[tuple[trimesh.Trimesh, Any]]:
    """(mesh in world coordinates, material index or None) of each triangle primitive of a mesh node."""
    node = d.item("nodes", node_i)
    mesh_i = node["mesh"]
    prims = d.item("meshes", mesh_i).get("primitives", [])
    mirrored = np.linalg.det(world[:3, :3]) < 0  # a mirroring transform turns the faces inside out
    out = []
    for k, prim in enumerate(prims):
        if not isinstance(prim, dict) or prim.get("mode", 4) not in (4, 5, 6):
            continue
        v, f, uv = _primitive(d, prim, f"meshes[{mesh_i}].primitives[{k}]")
        if len(v) == 0 or len(f) == 0:
            continue
        v = v @ world[:3, :3].T + world[:3, 3]
        f = f[:, ::-1] if mirrored else f
        visual = TextureVisuals(uv=uv) if uv is not None else None
        out.append((trimesh.Trimesh(v, f, visual=visual, process=False), prim.get("material")))
    return out


def _joined(pieces: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh of ``pieces``, keeping UVs only when every piece has them."""
    if len(pieces) == 1:
        mesh = pieces[0]
    else:
        base = np.cumsum([0] + [len(m.vertices) for m in pieces[:-1]])
        v = np.concatenate([m.vertices for m in pieces])
        f = np.concatenate([m.faces + b for m, b in zip(pieces, base)])
        uv = np.concatenate([m.visual.uv for m in pieces]) if all(has_uv(m) for m in pieces) else None
        mesh = trimesh.Trimesh(v, f, visual=TextureVisuals(uv=uv) if uv is not None else None, process=False)
    return mesh if has_uv(mesh) else box_project_uv(mesh)


def _components(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """Connected pieces of ``mesh``; vertices split only for UV seams (same position) count as joined."""
    _, weld = np.unique(np.round(mesh.vertices * 1e7).astype(np.int64), axis=0, return_inverse=True)
    welded = weld.ravel()[mesh.faces]
    adjacency = trimesh.graph.face_adjacency(welded)
    labels = trimesh.graph.connected_component_labels(adjacency, node_count=len(welded))
    if labels.max(initial=0) == 0:
        return [mesh]
    groups = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)]
    return [mesh.submesh([g], append=True) for g in groups]


def _extras(obj: Any) -> dict[str, Any]:
    extras = obj.get("extras") if isinstance(obj, dict) else None
    return extras if isinstance(extras, dict) else {}


def _pick_category(
    d: _Doc,
    names: list[str],
    hints: list[str],
    category: str | None,
    geometry: Callable[[], GeometryLabels | None],
) -> tuple[str, str]:
    """(category, where from): the caller's, else what the file states (labels, extras, names), else
    the part labeller's guess from the geometry (``geometry()``, asked only then)."""
    if category is not None:
        if category not in CATEGORIES:
            raise d.fail("shape_unknown_category", f"unknown category {category!r}")
        return category, "caller"
    found = infer_category([h for h in hints if any(h in vocabulary(c) for c in CATEGORIES)])
    if found:
        return found, "file"
    for obj in [*(d.list("nodes")), d.doc]:
        cat = _extras(obj).get("category")
        if cat in CATEGORIES:
            return cat, "file"
    found = category_from_names(names)  # "GlamVelvetSofa" is a chair
    if found:
        return found, "file"
    # The category whose vocabulary recognises the most part names, if it is unique.
    scores = {c: sum(label_from_name(c, n) is not None for n in names) for c in CATEGORIES}
    best = sorted(scores.values())
    if best[-1] > 0 and best[-1] > best[-2]:
        return max(scores, key=scores.__getitem__), "file"
    guess = geometry()
    if guess is not None:
        cat, prob = max(guess.category_probs.items(), key=lambda kv: kv[1])
        if prob >= MIN_CATEGORY_PROBABILITY:
            return cat, "geometry"
    raise d.fail(
        "shape_unknown_category",
        "cannot tell whether this is a chair, table or bed (nothing in the file names it and its geometry is "
        "ambiguous); pass the category (options.category, or --category) or label the parts (node extras.part_label)",
    )


def read_glb(
    path: str | Path,
    *,
    category: str | None = None,
    max_faces: int = 500_000,
    labeller: PartLabeller | None = None,
    up_axis: str = "auto",
) -> Shape:
    """Read a part-segmented shape from a GLB file, checking it thoroughly first.

    Parts are the mesh-carrying nodes of the default scene, in world coordinates; a node without a part
    name whose mesh holds several materials gives one part per material (``<node>_<material>``), and a
    file that is one unlabelled mesh is split into its connected components (``component_<k>``).

    A part's label (``Part.label_source``) is its node's ``extras.part_label`` if that resolves in the
    category's vocabulary (``extras``), else the first of its node, mesh and material names that
    ``tmt.labels.names.label_from_name`` resolves (``name``), else the ``labeller``'s guess from its
    geometry (``geometry``, with its probability), else the category root (``none``). The category is the
    caller's, else the labels', the root's extras, the names' (``GlamVelvetSofa`` is a chair), and last
    the labeller's from the geometry; ``Shape.category_source`` says which.

    Parts keep the file's UVs (TEXCOORD_0) or get box-projected metric UVs. ``Part.transform`` is the
    part's node world matrix (4, 4) float64 (shared by the parts split from one node), so a writer can
    keep the layout. A file in centimetres or millimetres is read in metres, with ``Shape.frame`` the
    scale that was applied (also in ``Part.transform``). A Z-up file (``up_axis="z"``, or with ``"auto"``
    parts whose names show +Z to be up: ``tmt.shapes.up_axis``) is read upright, the rotation in
    ``Shape.frame`` too.

    Raises
    ------
    InputError
        with a code listed in this module's docstring.
    """
    if up_axis not in UP_AXES:  # a caller's mistake, not a bad file
        raise ValueError(f"up_axis must be one of {UP_AXES}, not {up_axis!r}")
    src = str(path)
    p = Path(path)
    try:
        if not p.is_file():
            raise InputError(src, "shape_unreadable", "no such file")
        data = p.read_bytes()
    except OSError as err:
        raise InputError(src, "shape_unreadable", f"cannot read the file: {err.strerror or err}") from err
    if not data:
        raise InputError(src, "shape_empty", "the file is empty (0 bytes)")
    return _guarded(src, lambda: _read(src, p, data, category, max_faces, labeller, up_axis))


def check_glb(data: bytes, src: str = "shape", *, max_faces: int = 500_000) -> None:
    """Check a GLB's header, chunks, JSON, URIs, node graph, face count and accessor bounds.

    Decodes no geometry, so it is cheap enough for the API to run on an upload (a few ms for a
    typical shape). Raises ``InputError`` with the same codes as ``read_glb``, which runs it first.
    """
    if not data:
        raise InputError(src, "shape_empty", "the file is empty (0 bytes)")
    _guarded(src, lambda: _inspect(src, data, max_faces))


def _guarded(src: str, fn):
    """``fn()``, with what a malformed document makes Python raise turned into ``shape_corrupt``."""
    try:
        return fn()
    except InputError:
        raise
    except (
        KeyError,
        TypeError,
        ValueError,
        IndexError,
        AttributeError,
        OverflowError,
        struct.error,
        RecursionError,
        MemoryError,
    ) as err:
        raise InputError(src, "shape_corrupt", f"malformed glTF ({type(err).__name__}: {err})") from err


def _inspect(src: str, data: bytes, max_faces: int) -> tuple[_Doc, list[tuple[int, np.ndarray]]]:
    """The structural checks (see ``check_glb``); returns the document and its mesh nodes."""
    doc, bin_chunk = parse_container(src, data)
    d = _Doc(src, doc, bin_chunk)
    unsupported = gltf_decode.unsupported(d.list("extensionsRequired"))
    if unsupported:
        raise d.fail("shape_unsupported", f"the file requires {', '.join(unsupported)}, which we do not read")
    for i, img in enumerate(d.list("images")):
        if isinstance(img, dict) and "uri" in img:
            _data_uri(d, img["uri"], f"images[{i}]")
    mesh_nodes = _mesh_nodes(d)
    if not mesh_nodes:
        raise d.fail("shape_no_parts", "no node of the scene holds a mesh")
    prims = [
        (f"meshes[{m}].primitives[{k}]", prim)
        for i, _ in mesh_nodes
        for m in [d.item("nodes", i)["mesh"]]
        for k, prim in enumerate(d.item("meshes", m).get("primitives", []))
        if isinstance(prim, dict)
    ]
    total = sum(_triangle_count(d, prim) for _, prim in prims)
    if total > max_faces:
        raise d.fail("shape_too_many_faces", f"{total} triangles is more than the limit of {max_faces}")
    if total == 0:
        raise d.fail("shape_empty", "the meshes hold no triangles")
    for where, prim in prims:  # after the count: a claimed million faces is refused as that, not as corrupt
        if prim.get("mode", 4) in (4, 5, 6):
            gltf_decode.check_draco(d, prim, where)
            attrs = prim["attributes"]
            for index in (attrs["POSITION"], prim.get("indices"), attrs.get("TEXCOORD_0")):
                if index is not None:
                    d.accessor(index, decode=False)
    d.frame = units.metric_frame(d, mesh_nodes)
    if d.frame is not None:  # parts are read in metres; the frame lets a writer keep the file's units
        mesh_nodes = [(i, d.frame @ world) for i, world in mesh_nodes]
    return d, mesh_nodes


@dataclass
class _Entry:
    """A part before its label is known: its name, what the file says of it, and its mesh."""

    name: str
    mesh: trimesh.Trimesh
    transform: np.ndarray
    names: list[str]  # node, mesh and material names, for the name rules
    hint: str | None = None  # extras.part_label
    label: str | None = None
    source: str = "none"
    confidence: float = 0.0


def _material_name(d: _Doc, index: Any) -> str | None:
    materials = d.list("materials")
    if isinstance(index, int) and 0 <= index < len(materials) and isinstance(materials[index], dict):
        name = materials[index].get("name")
        return name if isinstance(name, str) and name else None
    return None


def _entries(d: _Doc, mesh_nodes: list[tuple[int, np.ndarray]]) -> list[_Entry]:
    """One entry per mesh node; a node whose mesh holds several materials gives one per material.

    A part's own name (extras.part_label, node or mesh name) wins; only a node that has none of those
    is split by material, since a file that merges a chair into one mesh still keeps its fabric and its
    wood in different primitives.
    """
    entries = []
    for i, world in mesh_nodes:
        prims = _node_primitives(d, i, world)
        if not prims:
            continue
        node = d.item("nodes", i)
        mesh_name = d.item("meshes", node["mesh"]).get("name")
        node_names = [x for x in (node.get("name"), mesh_name) if isinstance(x, str) and x]
        name = node_names[0] if node_names else f"node_{i}"
        hint = _extras(node).get("part_label")
        hint = hint if isinstance(hint, str) else None
        by_material: dict[Any, list[trimesh.Trimesh]] = {}
        for mesh, material in prims:
            by_material.setdefault(material, []).append(mesh)
        if len(by_material) > 1 and hint is None:
            for material, pieces in by_material.items():
                mat_name = _material_name(d, material)
                entries.append(_Entry(f"{name}_{mat_name or f'material_{material}'}", _joined(pieces), world,
                                      [*node_names, *([mat_name] if mat_name else [])]))
        else:
            mat_names = [n for n in (_material_name(d, m) for m in by_material) if n]
            entries.append(_Entry(name, _joined([m for m, _ in prims]), world, [*node_names, *mat_names], hint))
    used: set[str] = set()
    for e in entries:  # names must be unique within a shape
        base, k = e.name, 1
        while e.name in used:
            e.name, k = f"{base}_{k}", k + 1
        used.add(e.name)
    return entries


def _split_components(entries: list[_Entry]) -> list[_Entry]:
    """A file that is one unlabelled mesh: its connected pieces become the parts."""
    if len(entries) != 1 or entries[0].label is not None:
        return entries
    only = entries[0]
    pieces = _components(only.mesh)
    if len(pieces) == 1:
        return entries
    return [
        _Entry(f"component_{k}", m if has_uv(m) else box_project_uv(m), only.transform, only.names)
        for k, m in enumerate(pieces)
    ]


def _read(
    src: str,
    p: Path,
    data: bytes,
    category: str | None,
    max_faces: int,
    labeller: PartLabeller | None,
    up_axis: str,
) -> Shape:
    d, mesh_nodes = _inspect(src, data, max_faces)
    entries = _entries(d, mesh_nodes)
    if not entries:
        raise d.fail("shape_empty", "the meshes hold no triangles")
    roots = [n for n in d.list("nodes") if isinstance(n, dict) and "category" in _extras(n)]
    root = roots[0] if roots else {}
    scene_names = [n for n in (root.get("name"), *(s.get("name") for s in d.list("scenes") if isinstance(s, dict)))
                   if isinstance(n, str)]
    names = [n for e in entries for n in e.names] + scene_names
    hints = [e.hint for e in entries if e.hint]

    # The geometry is asked only when needed (a few ms a part): the category, when the file does not
    # say it, and the labels its names do not give. A one-mesh file is asked as its connected pieces.
    lazy: dict[str, Any] = {}

    def pieces() -> list[_Entry]:
        if "pieces" not in lazy:
            lazy["pieces"] = _split_components(entries)
        return lazy["pieces"]

    def category_geometry() -> GeometryLabels | None:
        if labeller is None or len(pieces()) < 2:  # one blob says nothing of what it is
            return None
        if "geometry" not in lazy:
            lazy["geometry"] = labeller.label([e.mesh for e in pieces()])
        return lazy["geometry"]

    # Up from the entries' names (a one-mesh file's pieces would share its names): before the pieces and
    # the geometry labels, which then see the shape upright.
    up_names = [[*e.names, *([e.hint.rsplit("/", 1)[-1]] if e.hint else [])] for e in entries]
    up, up_source = detect_up([e.mesh for e in entries], up_names, up_axis)
    if up is not None:  # a Z-up file: parts are read upright; the frame lets a writer give back its axes
        for e in entries:
            e.mesh.apply_transform(up)
            e.transform = up @ e.transform
        d.frame = up if d.frame is None else up @ d.frame

    cat, cat_source = _pick_category(d, names, hints, category, category_geometry)
    vocab = vocabulary(cat)
    for e in entries:
        if e.hint and vocab.resolve(e.hint):
            e.label, e.source, e.confidence = vocab.resolve(e.hint), "extras", 1.0
            continue
        for n in e.names:
            found = label_from_name(cat, n)
            if found:
                e.label, e.source, e.confidence = found, "name", 1.0
                break
    if len(entries) == 1 and entries[0].label is None:
        entries = pieces()
    if any(e.label is None for e in entries):
        geometry = lazy.get("geometry") if entries is lazy.get("pieces") else None
        if geometry is None and labeller is not None:
            geometry = labeller.label([e.mesh for e in entries])
        for k, e in enumerate(entries):
            if e.label is not None:
                continue
            if geometry is None:
                e.label, e.source, e.confidence = cat, "none", 0.0
            else:
                e.label, e.source = geometry.labels[cat][k], "geometry"
                e.confidence = geometry.confidence[cat][k]
    parts = [
        Part(e.name, e.label, e.mesh, transform=e.transform, label_source=e.source, label_confidence=e.confidence)
        for e in entries
    ]
    return Shape(
        category=cat,
        family=str(_extras(root).get("family", "unknown")),
        name=str(root.get("name") or p.stem),
        parts=parts,
        frame=d.frame,
        category_source=cat_source,
        up_source=up_source,
    )
