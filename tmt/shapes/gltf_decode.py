"""Compressed glTF geometry for the GLB reader: Draco primitives and meshopt buffer views.

``KHR_draco_mesh_compression`` (decoded with DracoPy) replaces a primitive's data by one Draco stream; its
accessors keep their counts (but no buffer view), so the face limit is checked before decoding and the
decoded counts must match them. ``EXT_meshopt_compression`` and ``KHR_meshopt_compression`` (decoded with
meshopt) compress buffer views: the view's own ``buffer`` is then a fallback that may hold no data at all.
``KHR_mesh_quantization`` needs no decoding: its integer accessors read like any other.

Data that does not decode raises ``shape_decode_failed`` naming the primitive or buffer view and the
extension; malformed extension objects raise ``shape_corrupt``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import DracoPy
import meshopt
import numpy as np

if TYPE_CHECKING:  # glb_io imports this module
    from tmt.shapes.glb_io import _Doc

DRACO = "KHR_draco_mesh_compression"
MESHOPT = "EXT_meshopt_compression"
# Khronos' ratification of the same scheme: the same JSON, plus the COLOR filter and version 1 of the
# attribute codec (the decoder reads the version from the data)
KHR_MESHOPT = "KHR_meshopt_compression"
DECODED = {DRACO, MESHOPT, KHR_MESHOPT, "KHR_mesh_quantization"}
# Required extensions that only change materials, textures or lights: the reader drops those (the output
# gets library materials), so it reads such files correctly. Anything else required may change geometry.
APPEARANCE_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_")
MESHOPT_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
MESHOPT_FILTERS = {
    MESHOPT: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL"),
    KHR_MESHOPT: ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR"),
}
# A compressed view of zeros decodes to far more than it stores: cap what a file's views may decode to
# (256 MiB is ~10x the vertex data of a 500k-face shape), so a small upload cannot claim gigabytes.
MAX_DECODED_BYTES = 1 << 28


def unsupported(required: Iterable[Any]) -> list[str]:
    """The names in ``extensionsRequired`` that the reader cannot honour."""
    return [
        str(ext)
        for ext in required
        if ext not in DECODED and not (isinstance(ext, str) and ext.startswith(APPEARANCE_PREFIXES))
    ]


def extension(obj: Any, name: str) -> Any:
    """``obj.extensions[name]`` (None when absent)."""
    extensions = obj.get("extensions") if isinstance(obj, dict) else None
    return extensions.get(name) if isinstance(extensions, dict) else None


def meshopt_extension(obj: Any) -> tuple[str, Any] | None:
    """(name, value) of the meshopt extension on a buffer or buffer view, EXT or KHR, or None."""
    for name in (KHR_MESHOPT, MESHOPT):
        ext = extension(obj, name)
        if ext is not None:
            return name, ext
    return None


def is_fallback_buffer(buf: dict[str, Any]) -> bool:
    """A buffer that only meshopt-compressed views refer to, so it may hold no data."""
    found = meshopt_extension(buf)
    return found is not None and isinstance(found[1], dict) and found[1].get("fallback") is True


def _count(d: _Doc, obj: dict[str, Any], key: str, where: str, default: int | None = None) -> int:
    value = obj.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise d.fail("shape_corrupt", f"{where}: {key} is not a non-negative integer")
    return value


# ---------------------------------------------------------------------------------------------- meshopt


def meshopt_view(
    d: _Doc, index: int, view: dict[str, Any], name: str, ext: Any, decode: bool
) -> tuple[bytes, int, int, int | None]:
    """``(data, offset, length, stride)`` of a meshopt-compressed buffer view, like ``_Doc.view``.

    The compressed range is checked against its buffer; with ``decode`` False nothing is decoded (the data
    is then empty, the length the decoded one). Decoded views are kept in ``d.decoded_views``.
    """
    where = f"bufferViews[{index}].extensions.{name}"
    if not isinstance(ext, dict):
        raise d.fail("shape_corrupt", f"{where} is not an object")
    src_i = _count(d, ext, "buffer", where)
    offset, length = _count(d, ext, "byteOffset", where, 0), _count(d, ext, "byteLength", where)
    count, stride = _count(d, ext, "count", where), _count(d, ext, "byteStride", where)
    mode, filt = ext.get("mode"), ext.get("filter", "NONE")
    if mode not in MESHOPT_MODES or filt not in MESHOPT_FILTERS[name]:
        raise d.fail("shape_corrupt", f"{where}: unknown mode {mode!r} or filter {filt!r}")
    if src_i >= len(d.buffers) or offset + length > len(d.buffers[src_i]):
        raise d.fail("shape_corrupt", f"{where}: the compressed data lies outside its buffer")
    size = count * stride
    if size + sum(len(v) for i, v in d.decoded_views.items() if i != index) > MAX_DECODED_BYTES:
        raise d.fail("shape_decode_failed", f"{where}: decodes to more than {MAX_DECODED_BYTES >> 20} MiB")
    view_stride = view.get("byteStride", stride if mode == "ATTRIBUTES" else None)
    if not decode:
        return b"", 0, size, view_stride
    if index not in d.decoded_views:
        data = d.buffers[src_i][offset : offset + length]
        try:
            rows = meshopt.decode_gltf_buffer(data, count, stride, mode, filt)
        except Exception as err:  # noqa: BLE001 - a decoder of hostile bytes: what it raises is a bad file
            raise d.fail("shape_decode_failed", f"{where}: the {mode} data does not decode ({err})") from None
        d.decoded_views[index] = np.ascontiguousarray(rows).tobytes()
    return d.decoded_views[index], 0, size, view_stride


# ---------------------------------------------------------------------------------------------- Draco


def _draco_ext(d: _Doc, prim: dict[str, Any], where: str) -> dict[str, Any] | None:
    ext = extension(prim, DRACO)
    if ext is None:
        return None
    attrs = ext.get("attributes") if isinstance(ext, dict) else None
    if not isinstance(attrs, dict) or not all(isinstance(v, int) for v in attrs.values()):
        raise d.fail("shape_corrupt", f"{where}.extensions.{DRACO} has no valid attributes")
    if prim.get("mode", 4) != 4 or "indices" not in prim:
        raise d.fail("shape_corrupt", f"{where}: a Draco primitive must be indexed triangles")
    return ext


def _varint(data: bytes, i: int) -> tuple[int, int]:
    """(value, next offset) of a LEB128 varint; ValueError past the end or beyond 32 bits."""
    value = shift = 0
    while True:
        if i >= len(data) or shift > 28:
            raise ValueError("truncated varint")
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, i


def draco_face_count(stream: bytes) -> int | None:
    """The triangle count a Draco 2.2 mesh stream's header states, or None where it is not read here.

    Read before decoding, so a few bytes that claim a billion faces are refused without the decoder
    allocating for them. The header (Draco bitstream spec): "DRACO", version major and minor, encoder
    type (1: mesh), method (0 sequential, 1 edgebreaker), 16 flag bits; with no metadata, the connectivity
    follows: sequential gives the face count first, edgebreaker a traversal byte and the vertex count first.
    """
    if len(stream) < 11 or stream[:5] != b"DRACO" or stream[5:7] != b"\x02\x02" or stream[7] != 1:
        return None
    method, flags = stream[8], int.from_bytes(stream[9:11], "little")
    if flags & 0x8000 or method not in (0, 1):  # metadata comes first: not parsed here
        return None
    try:
        if method == 0:
            return _varint(stream, 11)[0]
        _, i = _varint(stream, 12)  # after the traversal type: the encoded vertices
        return _varint(stream, i)[0]
    except ValueError:
        return None


def check_draco(d: _Doc, prim: dict[str, Any], where: str) -> None:
    """The structural checks of a Draco primitive: its extension, the range of its stream, and the face
    count its header states against the indices accessor's."""
    ext = _draco_ext(d, prim, where)
    if ext is None:
        return
    buf, off, length, _ = d.view(ext.get("bufferView"), decode=False)
    stated = draco_face_count(bytes(buf[off : off + min(length, 64)]))
    declared = _count(d, d.item("accessors", prim["indices"]), "count", f"accessors[{prim['indices']}]") // 3
    if stated is not None and stated != declared:
        raise d.fail(
            "shape_decode_failed",
            f"{where}: the {DRACO} stream states {stated} triangles where accessors[{prim['indices']}] "
            f"declares {declared}",
        )


def draco_accessors(d: _Doc, prim: dict[str, Any], where: str) -> dict[int, np.ndarray]:
    """Decode a Draco primitive: {accessor index: (count, width) array} for its indices and attributes.

    Empty for a primitive without Draco. The arrays have the accessor's component type, before
    ``normalized`` is applied (``_Doc.accessor`` does that).
    """
    ext = _draco_ext(d, prim, where)
    if ext is None or prim["indices"] in d.decoded:  # not Draco, or a shared mesh decoded already
        return {}
    buf, off, length, _ = d.view(ext.get("bufferView"))
    try:
        mesh = DracoPy.decode(bytes(buf[off : off + length]))
        faces = np.asarray(mesh.faces, dtype=np.int64)
        decoded = {
            name: np.asarray(mesh.get_attribute_by_unique_id(uid)["data"])
            for name, uid in ext["attributes"].items()
            if name in prim["attributes"]
        }
    except Exception as err:  # noqa: BLE001 - a decoder of hostile bytes: what it raises is a bad file
        raise d.fail("shape_decode_failed", f"{where}: the {DRACO} data does not decode ({err})") from None
    arrays = {prim["indices"]: faces.reshape(-1, 1)}
    arrays.update({prim["attributes"][name]: data for name, data in decoded.items()})
    out = {}
    for acc_i, data in arrays.items():
        acc = d.item("accessors", acc_i)
        dtype, width = d.accessor_layout(acc_i)
        if data.ndim == 1:
            data = data[:, None]
        if data.shape != (int(acc["count"]), width):
            raise d.fail(
                "shape_decode_failed",
                f"{where}: {DRACO} decoded {data.shape[0]} x {data.shape[1]} values where "
                f"accessors[{acc_i}] declares {acc['count']} x {width}",
            )
        out[acc_i] = data.astype(dtype, copy=False)
    return out
