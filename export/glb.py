"""A small binary glTF 2.0 (GLB) builder with deterministic output.

The JSON is written with sorted keys and no whitespace, and the binary chunk is laid out in call order,
so the same calls give the same bytes. Only what a caller adds is written: no implicit defaults.

Example
-------
>>> b = GlbBuilder()
>>> pos = b.add_accessor(vertices.astype(np.float32), target=ARRAY_BUFFER, bounds=True)
>>> idx = b.add_accessor(faces.astype(np.uint32).ravel(), target=ELEMENT_ARRAY_BUFFER)
>>> mesh = b.add_mesh("box", [{"attributes": {"POSITION": pos}, "indices": idx}])
>>> b.add_scene([b.add_node("box", mesh=mesh)])
>>> data = b.to_bytes()
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942

COMPONENT_TYPES = {
    np.dtype(np.int8): 5120,
    np.dtype(np.uint8): 5121,
    np.dtype(np.int16): 5122,
    np.dtype(np.uint16): 5123,
    np.dtype(np.uint32): 5125,
    np.dtype(np.float32): 5126,
}
COMPONENT_DTYPES = {v: k for k, v in COMPONENT_TYPES.items()}
TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_TYPES_BY_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def _plain(value: Any) -> Any:
    """JSON-ready copy of ``value`` (numpy scalars and arrays become Python numbers and lists)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


class GlbBuilder:
    """Accumulates glTF objects and binary data; ``to_bytes`` writes the GLB container."""

    def __init__(self, generator: str = "tmt") -> None:
        self._bin = bytearray()
        self._doc: dict[str, list[dict[str, Any]]] = {}
        self._asset: dict[str, Any] = {"version": "2.0", "generator": generator}
        self._scene: int | None = None
        self._used: set[str] = set()
        self._required: set[str] = set()
        self.extras: dict[str, Any] | None = None

    # ------------------------------------------------------------------ generic
    def _add(self, kind: str, obj: dict[str, Any]) -> int:
        items = self._doc.setdefault(kind, [])
        items.append(_plain(obj))
        return len(items) - 1

    def add(self, kind: str, obj: dict[str, Any]) -> int:
        """Append a raw object to a top-level array (``materials``, ``samplers``, ``cameras``...)."""
        return self._add(kind, obj)

    def use_extension(self, name: str, required: bool = False) -> None:
        """List ``name`` in ``extensionsUsed`` (and ``extensionsRequired`` if ``required``)."""
        self._used.add(name)
        if required:
            self._required.add(name)

    # ------------------------------------------------------------------ binary data
    def add_buffer_view(self, data: bytes, target: int | None = None, byte_stride: int | None = None) -> int:
        """Append ``data`` to the BIN chunk at a 4-byte aligned offset; return the buffer view index."""
        self._bin.extend(b"\x00" * (-len(self._bin) % 4))
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self._bin), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        if byte_stride is not None:
            view["byteStride"] = byte_stride
        self._bin.extend(data)
        return self._add("bufferViews", view)

    def add_accessor(
        self,
        array: np.ndarray,
        *,
        target: int | None = None,
        bounds: bool = False,
        normalized: bool = False,
        type: str | None = None,
    ) -> int:
        """Store ``array`` in its own buffer view and describe it with an accessor.

        Parameters
        ----------
        array : (n,) or (n, k) array of int8/uint8/int16/uint16/uint32/float32; k in 1, 2, 3, 4, 16
        target : ARRAY_BUFFER for vertex attributes, ELEMENT_ARRAY_BUFFER for indices
        bounds : write ``min``/``max`` (required for POSITION)
        type : glTF accessor type; inferred from the width if omitted
        """
        arr = np.ascontiguousarray(array)
        if arr.dtype not in COMPONENT_TYPES:
            raise TypeError(f"unsupported accessor dtype {arr.dtype}")
        width = 1 if arr.ndim == 1 else int(np.prod(arr.shape[1:]))
        acc: dict[str, Any] = {
            "bufferView": self.add_buffer_view(arr.tobytes(), target),
            "componentType": COMPONENT_TYPES[arr.dtype],
            "count": int(arr.shape[0]),
            "type": type or _TYPES_BY_WIDTH[width],
        }
        if normalized:
            acc["normalized"] = True
        if bounds and arr.shape[0]:
            flat = arr.reshape(arr.shape[0], -1)
            acc["min"] = flat.min(axis=0).tolist()
            acc["max"] = flat.max(axis=0).tolist()
        return self._add("accessors", acc)

    def add_image(self, data: bytes, mime_type: str, name: str | None = None) -> int:
        """Embed an encoded image (PNG/JPEG bytes) in the BIN chunk."""
        img: dict[str, Any] = {"bufferView": self.add_buffer_view(data), "mimeType": mime_type}
        if name:
            img["name"] = name
        return self._add("images", img)

    # ------------------------------------------------------------------ objects
    def add_sampler(self, sampler: dict[str, Any] | None = None) -> int:
        return self._add("samplers", dict(sampler or {}))

    def add_texture(self, source: int, sampler: int | None = None, **extra: Any) -> int:
        tex: dict[str, Any] = {"source": source, **extra}
        if sampler is not None:
            tex["sampler"] = sampler
        return self._add("textures", tex)

    def add_material(self, material: dict[str, Any]) -> int:
        return self._add("materials", dict(material))

    def add_mesh(self, name: str | None, primitives: list[dict[str, Any]], extras: dict | None = None) -> int:
        mesh: dict[str, Any] = {"primitives": primitives}
        if name:
            mesh["name"] = name
        if extras:
            mesh["extras"] = extras
        return self._add("meshes", mesh)

    def add_node(
        self,
        name: str | None = None,
        *,
        mesh: int | None = None,
        children: list[int] | None = None,
        extras: dict[str, Any] | None = None,
        translation=None,
        rotation=None,
        scale=None,
        matrix=None,
    ) -> int:
        """Add a node; give either ``matrix`` (16 floats, column-major) or any of T/R/S (R an xyzw quaternion)."""
        node: dict[str, Any] = {}
        for key, value in (
            ("name", name),
            ("mesh", mesh),
            ("extras", extras),
            ("translation", translation),
            ("rotation", rotation),
            ("scale", scale),
            ("matrix", matrix),
        ):
            if value is not None:
                node[key] = (
                    [float(x) for x in value]
                    if key in ("translation", "rotation", "scale", "matrix")
                    else value
                )
        if children:
            node["children"] = list(children)
        return self._add("nodes", node)

    def set_children(self, node: int, children: list[int]) -> None:
        self._doc["nodes"][node]["children"] = [int(c) for c in children]

    def add_scene(self, nodes: list[int], name: str | None = None, default: bool = True) -> int:
        scene: dict[str, Any] = {"nodes": list(nodes)}
        if name:
            scene["name"] = name
        index = self._add("scenes", scene)
        if default or self._scene is None:
            self._scene = index
        return index

    # ------------------------------------------------------------------ output
    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"asset": dict(self._asset)}
        doc.update({k: v for k, v in self._doc.items() if v})
        if self._bin:
            doc["buffers"] = [{"byteLength": len(self._bin)}]
        if self._scene is not None:
            doc["scene"] = self._scene
        if self._used:
            doc["extensionsUsed"] = sorted(self._used)
        if self._required:
            doc["extensionsRequired"] = sorted(self._required)
        if self.extras:
            doc["extras"] = _plain(self.extras)
        return doc

    def to_bytes(self) -> bytes:
        """The GLB file (see ``glb_bytes``)."""
        return glb_bytes(self.to_json(), bytes(self._bin))


def glb_bytes(doc: dict[str, Any], binary: bytes | None) -> bytes:
    """A GLB file: 12-byte header, JSON chunk (sorted keys, space padded), BIN chunk (zero padded) if any."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    js = _pad(text.encode("utf-8"), b" ")
    chunks = struct.pack("<II", len(js), CHUNK_JSON) + js
    if binary:
        bn = _pad(binary, b"\x00")
        chunks += struct.pack("<II", len(bn), CHUNK_BIN) + bn
    return GLB_MAGIC + struct.pack("<II", 2, 12 + len(chunks)) + chunks
