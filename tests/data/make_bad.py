"""Write the hostile-input corpus under ``tests/data/bad/`` and its ``manifest.json``.

``.venv/bin/python tests/data/make_bad.py`` rewrites it; every file is small (under 50 KB) and made from
scratch here, so this script is the record of what each one is. Photos are in ``bad/photos/``, shapes
in ``bad/shapes/``. The manifest maps each file (its path under ``bad/``) to:

- ``role``: the form field / CLI flag it is sent as (``photo`` or ``shape``; the other one is the
  bundled sample);
- ``api``: ``{"at": "submit", "status": 4xx, "code"}`` when ``POST /transfer`` refuses it, or
  ``{"at": "job", "status": 202, "code"}`` when only the worker can tell (decoding pixels or vertices):
  the job then fails with that code (``tests/api/test_hostile.py``, with the test stack's limits);
- ``cli``: ``{"exit": 2, "code"}`` for ``tmt transfer`` with the default limits
  (``tests/services/test_cli_hostile.py``).

``requests`` lists the bad requests built from these files (wrong content types, odd file names,
oversize uploads, which are made at test time rather than committed) with the answer each must get.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent / "bad"
OUT = ROOT / "photos"
SHAPES = ROOT / "shapes"


def _encode(array: np.ndarray, fmt: str, **options) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, fmt, **options)
    return buffer.getvalue()


def _chair_like(size: int = 64) -> np.ndarray:
    """A dark blob on white: a valid photo that the broken variants start from."""
    image = np.full((size, size, 3), 250, np.uint8)
    image[size // 4 : 3 * size // 4, size // 3 : 2 * size // 3] = (90, 60, 40)
    return image


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return (
        struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)
    )


def _png_bomb(width: int, height: int) -> bytes:
    """A valid PNG header claiming width x height, with the start of a zero-filled stream."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    compressor = zlib.compressobj(9)
    idat = compressor.compress(b"\x00" * 200_000) + compressor.flush(zlib.Z_SYNC_FLUSH)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", idat)
        + _png_chunk(b"IEND", b"")
    )


def _jpeg_bomb(width: int, height: int) -> bytes:
    """A small JPEG whose frame header (SOF0) claims width x height."""
    data = bytearray(_encode(_chair_like(), "JPEG", quality=80))
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def _webp_bomb(width: int, height: int) -> bytes:
    """An extended WebP (VP8X) header with a huge canvas and a tiny frame inside it."""
    frame = _encode(_chair_like(), "WEBP", lossless=True)[12:]  # the VP8L chunk of a real image
    vp8x = b"VP8X" + struct.pack("<I", 10) + b"\x00\x00\x00\x00" + (width - 1).to_bytes(3, "little")
    vp8x += (height - 1).to_bytes(3, "little")
    body = b"WEBP" + vp8x + frame
    return b"RIFF" + struct.pack("<I", len(body)) + body


def _truncate(data: bytes, share: float = 0.5) -> bytes:
    return data[: int(len(data) * share)]


def _jpeg_corrupt_body() -> bytes:
    """A JPEG whose entropy-coded data is overwritten with 0xFF fill bytes."""
    data = bytearray(_encode(_chair_like(128), "JPEG", quality=90))
    start = data.index(b"\xff\xda") + 20
    data[start : start + 300] = b"\xff" * 300
    return bytes(data)


def _jpeg_bad_huffman() -> bytes:
    """A JPEG whose Huffman table is garbage."""
    data = bytearray(_encode(_chair_like(), "JPEG", quality=80))
    start = data.index(b"\xff\xc4") + 5
    data[start : start + 40] = b"\xff" * 40
    return bytes(data)


def _png_bad_crc() -> bytes:
    data = bytearray(_encode(_chair_like(), "PNG"))
    data[29] ^= 0xFF  # the last byte of the IHDR CRC
    return bytes(data)


def _minimal_glb() -> bytes:
    document = b'{"asset":{"version":"2.0"}}   '[:28]
    chunk = struct.pack("<I", len(document)) + b"JSON" + document
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunk)) + chunk


SVG = (
    b'<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg" width="64" height="64">'
    b'<rect width="32" height="32"/></svg>\n'
)


def photo_cases() -> dict[str, tuple[bytes, str]]:
    """file name -> (content, the code ``load_photo`` + ``separate_object`` raise)."""
    chair = _chair_like()
    return {
        "empty.jpg": (b"", "photo_empty"),
        "truncated.jpg": (_truncate(_encode(_chair_like(128), "JPEG", quality=90)), "photo_corrupt"),
        "truncated.png": (_truncate(_encode(_chair_like(128), "PNG")), "photo_corrupt"),
        "truncated.webp": (_truncate(_encode(_chair_like(128), "WEBP", quality=90)), "photo_corrupt"),
        "corrupt_body.jpg": (_jpeg_corrupt_body(), "photo_corrupt"),
        "bad_huffman.jpg": (_jpeg_bad_huffman(), "photo_corrupt"),
        "bad_crc.png": (_png_bad_crc(), "photo_corrupt"),
        "polyglot.png": (
            b"\x89PNG\r\n\x1a\n" + b"<html><script>alert(1)</script></html>" * 8,
            "photo_corrupt",
        ),
        "image.gif": (_encode(chair, "GIF"), "photo_unsupported_format"),
        "image.bmp": (_encode(chair, "BMP"), "photo_unsupported_format"),
        "image.tiff": (_encode(chair, "TIFF"), "photo_unsupported_format"),
        "document.pdf": (
            b"%PDF-1.4\n1 0 obj << /Type /Catalog >> endobj\ntrailer << /Root 1 0 R >>\n%%EOF\n",
            "photo_unsupported_format",
        ),
        "notes_named_like_a.jpg": (
            b"This is a shopping list, not a photo.\nchair\ntable\n",
            "photo_unsupported_format",
        ),
        "drawing.svg": (SVG, "photo_unsupported_format"),
        "model.glb": (_minimal_glb(), "photo_unsupported_format"),
        "iphone.heic": (
            b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic" + b"\x00" * 64,
            "photo_unsupported_format",
        ),
        "bomb.png": (_png_bomb(100_000, 100_000), "photo_too_many_pixels"),
        "bomb_64mp.png": (_png_bomb(8_000, 8_000), "photo_too_many_pixels"),
        "bomb.jpg": (_jpeg_bomb(60_000, 60_000), "photo_too_many_pixels"),
        "bomb.webp": (_webp_bomb(16_384, 16_384), "photo_too_many_pixels"),
        "tiny.png": (_encode(chair[:4, :4], "PNG"), "photo_too_small"),
        "sliver.png": (_encode(np.zeros((20, 400, 3), np.uint8), "PNG"), "photo_too_small"),
        "blank_white.png": (_encode(np.full((256, 256, 3), 255, np.uint8), "PNG"), "photo_no_object"),
        "blank_grey.jpg": (
            _encode(np.full((200, 300, 3), 128, np.uint8), "JPEG", quality=85),
            "photo_no_object",
        ),
        "fully_transparent.png": (_encode(np.zeros((128, 128, 4), np.uint8), "PNG"), "photo_no_object"),
        "zip_named_like_a.jpg": (_zip({"a.txt": b"hello"}), "photo_unsupported_format"),
        "html_named_like_a.png": (
            b"<!doctype html><title>x</title><img src=x onerror=alert(1)>",
            "photo_unsupported_format",
        ),
        "zero_width.png": (_png_bomb(0, 64), "photo_corrupt"),
        "riff_not_webp.webp": (
            b"RIFF" + struct.pack("<I", 4) + b"AVI LIST" + b"\x00" * 32,
            "photo_unsupported_format",
        ),
    }


# ---------------------------------------------------------------------------------------------- shapes

GLB_JSON, GLB_BIN = 0x4E4F534A, 0x004E4942


def _box() -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) float32 corners of a 0.4 m seat-sized box and its (12, 3) triangles."""
    v = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (0.4, 0.45) for z in (-0.2, 0.2)], np.float32)
    f = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ],
        np.uint32,
    )
    return v, f


def _glb_parts(doc: dict, bin_chunk: bytes) -> bytes:
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), GLB_JSON) + js
    if bin_chunk:
        bin_chunk += b"\x00" * (-len(bin_chunk) % 4)
        body += struct.pack("<II", len(bin_chunk), GLB_BIN) + bin_chunk
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _doc(vertices: np.ndarray | None = None, faces: np.ndarray | None = None) -> tuple[dict, bytes]:
    """A one-part chair seat: its glTF JSON and BIN chunk, for the cases to break."""
    v, f = _box()
    v = v if vertices is None else vertices
    f = f if faces is None else faces
    vb, fb = v.astype("<f4").tobytes(), f.astype("<u4").tobytes()
    doc = {
        "asset": {"version": "2.0", "generator": "tests/data/make_bad.py"},
        "buffers": [{"byteLength": len(vb) + len(fb)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(vb), "target": 34962},
            {"buffer": 0, "byteOffset": len(vb), "byteLength": len(fb), "target": 34963},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3"},
            {"bufferView": 1, "componentType": 5125, "count": f.size, "type": "SCALAR"},
        ],
        "meshes": [
            {"name": "seat", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}
        ],
        "nodes": [{"name": "seat", "mesh": 0, "extras": {"category": "chair"}}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return doc, vb + fb


def good_glb() -> bytes:
    """The valid seat every broken shape starts from (``tmt transfer`` accepts it)."""
    return _glb_parts(*_doc())


def _edit(fn, vertices=None, faces=None) -> bytes:
    doc, bin_chunk = _doc(vertices, faces)
    fn(doc)
    return _glb_parts(doc, bin_chunk)


def _set(path: str, value):
    """An edit that sets ``doc[a][b]...`` (path ``"a.b.c"``, integers index lists) to ``value``."""

    def fn(doc):
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        target = doc
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value

    return fn


def _draco_over_positions(doc: dict) -> None:
    ext = {"bufferView": 0, "attributes": {"POSITION": 0}}
    doc["meshes"][0]["primitives"][0]["extensions"] = {"KHR_draco_mesh_compression": ext}
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]


def _meshopt_over_positions(doc: dict) -> None:
    view, count = doc["bufferViews"][0], doc["accessors"][0]["count"]
    view["extensions"] = {
        "EXT_meshopt_compression": {
            "buffer": 0,
            "byteLength": view["byteLength"],
            "byteStride": 12,
            "count": count,
            "mode": "ATTRIBUTES",
        }
    }
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["EXT_meshopt_compression"]


def external_uri_glb(uri: str | None, image_uri: str | None = None) -> bytes:
    """A GLB whose buffer (``uri``; None keeps the BIN chunk) or an image lives elsewhere: must be refused,
    never fetched."""
    doc, bin_chunk = _doc()
    if uri is not None:
        doc["buffers"][0]["uri"] = uri
        bin_chunk = b""
    if image_uri:
        doc["images"] = [{"uri": image_uri}]
    return _glb_parts(doc, bin_chunk)


def _deep_graph(depth: int) -> bytes:
    def fn(doc):
        doc["nodes"] = [{"name": f"n{k}", "children": [k + 1]} for k in range(depth)] + [
            {"name": "seat", "mesh": 0, "extras": {"category": "chair"}}
        ]

    return _edit(fn)


def _many_nodes(count: int) -> bytes:
    def fn(doc):
        doc["nodes"] += [{} for _ in range(count)]

    return _edit(fn)


def _zip(files: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in files.items():
            z.writestr(zipfile.ZipInfo(name, (2020, 1, 1, 0, 0, 0)), data)
    return buffer.getvalue()


def _with_header(data: bytes, length: int | None = None, version: int | None = None) -> bytes:
    magic, v, n = struct.unpack_from("<4sII", data)
    return (
        struct.pack("<4sII", magic, v if version is None else version, n if length is None else length)
        + data[12:]
    )


def _chunk_length(data: bytes, chunk: int, length: int) -> bytes:
    """Overwrite the length field of chunk ``chunk`` (0 JSON, 1 BIN)."""
    out = bytearray(data)
    off = 12
    for _ in range(chunk):
        off += 8 + struct.unpack_from("<I", data, off)[0]
    out[off : off + 4] = struct.pack("<I", length)
    return bytes(out)


def _json_chunk(raw: bytes) -> bytes:
    raw += b" " * (-len(raw) % 4)
    body = struct.pack("<II", len(raw), GLB_JSON) + raw
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _nan_vertices(value: float) -> np.ndarray:
    v = _box()[0].copy()
    v[3, 1] = value
    return v


# where the API finds it ("submit" at POST, "job" in the worker), the API status and code, the CLI code
S, J = "submit", "job"


def shape_cases() -> dict[str, tuple[bytes, str, int, str, str]]:
    """file name -> (content, where the API refuses it, API status, API code, CLI code)."""
    good = good_glb()
    corrupt = (S, 422, "shape_corrupt", "shape_corrupt")
    not_glb = (S, 415, "shape_not_glb", "shape_corrupt")
    external = (S, 422, "shape_external_uri", "shape_external_uri")
    jpeg = _encode(_chair_like(), "JPEG", quality=80)
    return {
        "empty.glb": (b"", S, 422, "shape_empty", "shape_empty"),
        "truncated_header.glb": (good[:7], *corrupt),
        "truncated_half.glb": (good[: len(good) // 2], *corrupt),
        "bad_magic.glb": (b"GLTF" + good[4:], *not_glb),
        "version_1.glb": (_with_header(good, version=1), *corrupt),
        "length_too_long.glb": (_with_header(good, length=len(good) + 4096), *corrupt),
        "length_4gb.glb": (_with_header(good, length=0xFFFFFFFF), *corrupt),
        "json_chunk_past_end.glb": (_chunk_length(good, 0, 0x7FFFFFF0), *corrupt),
        "bin_chunk_past_end.glb": (_chunk_length(good, 1, 1 << 30), *corrupt),
        "first_chunk_bin.glb": (good[:16] + struct.pack("<I", GLB_BIN) + good[20:], *corrupt),
        "bad_json.glb": (_json_chunk(b'{"asset": {"version": "2.0"'), *corrupt),
        "json_not_object.glb": (_json_chunk(b"[1, 2, 3]"), *corrupt),
        "json_not_utf8.glb": (_json_chunk(b'{"asset":{"version":"2.0"},"x":"\xff\xfe"}'), *corrupt),
        "json_nesting_bomb.glb": (
            _json_chunk(b'{"asset":{"version":"2.0"},"extras":' + b"[" * 20_000 + b"]" * 20_000 + b"}"),
            *corrupt,
        ),
        "no_asset.glb": (_edit(lambda d: d.pop("asset")), *corrupt),
        "buffer_view_out_of_range.glb": (_edit(_set("bufferViews.0.byteOffset", 1 << 20)), *corrupt),
        "buffer_view_negative.glb": (_edit(_set("bufferViews.1.byteOffset", -64)), *corrupt),
        "buffer_view_missing_buffer.glb": (_edit(_set("bufferViews.0.buffer", 7)), *corrupt),
        "buffer_length_lie.glb": (_edit(_set("buffers.0.byteLength", 1 << 24)), *corrupt),
        "accessor_out_of_range.glb": (_edit(_set("accessors.0.count", 10_000)), *corrupt),
        "accessor_offset_past_view.glb": (_edit(_set("accessors.1.byteOffset", 4096)), *corrupt),
        "accessor_missing.glb": (_edit(_set("meshes.0.primitives.0.indices", 42)), *corrupt),
        "accessor_bad_component_type.glb": (_edit(_set("accessors.0.componentType", 9999)), *corrupt),
        "accessor_count_infinite.glb": (_edit(_set("accessors.1.count", float("inf"))), *corrupt),
        "stride_too_small.glb": (_edit(_set("bufferViews.0.byteStride", 4)), *corrupt),
        "index_out_of_range.glb": (
            _edit(lambda d: None, faces=np.where(_box()[1] == 7, 60_000, _box()[1]).astype(np.uint32)),
            J,
            202,
            "shape_corrupt",
            "shape_corrupt",
        ),
        "nan_vertices.glb": (
            _edit(lambda d: None, vertices=_nan_vertices(np.nan)),
            J,
            202,
            "shape_non_finite",
            "shape_non_finite",
        ),
        "inf_vertices.glb": (
            _edit(lambda d: None, vertices=_nan_vertices(np.inf)),
            J,
            202,
            "shape_non_finite",
            "shape_non_finite",
        ),
        "nan_transform.glb": (
            _edit(_set("nodes.0.translation", [float("nan"), 0.0, 0.0])),
            S,
            422,
            "shape_non_finite",
            "shape_non_finite",
        ),
        "million_faces.glb": (
            _edit(_set("accessors.1.count", 3_000_000)),
            S,
            422,
            "shape_too_many_faces",
            "shape_too_many_faces",
        ),
        "strip_million_faces.glb": (
            _edit(
                lambda d: (
                    _set("accessors.0.count", 2_000_000)(d),
                    d["meshes"][0]["primitives"][0].update(mode=5),
                    d["meshes"][0]["primitives"][0].pop("indices"),
                )
            ),
            S,
            422,
            "shape_too_many_faces",
            "shape_too_many_faces",
        ),
        "deep_graph.glb": (_deep_graph(200), S, 422, "shape_graph_too_deep", "shape_graph_too_deep"),
        "too_many_nodes.glb": (_many_nodes(10_001), S, 422, "shape_too_many_nodes", "shape_too_many_nodes"),
        "node_cycle.glb": (_edit(_set("nodes.0.children", [0])), *corrupt),
        "node_cycle_two.glb": (
            _edit(
                lambda d: (
                    d["nodes"].append({"name": "back", "children": [0]}),
                    d["nodes"][0].update(children=[1]),
                )
            ),
            *corrupt,
        ),
        "node_missing.glb": (_edit(_set("scenes.0.nodes", [99])), *corrupt),
        "scene_missing.glb": (_edit(_set("scene", 3)), *corrupt),
        "external_buffer_http.glb": (external_uri_glb("http://127.0.0.1:9/evil.bin"), *external),
        "external_buffer_file.glb": (external_uri_glb("file:///etc/passwd"), *external),
        "external_buffer_relative.glb": (external_uri_glb("../../secret.bin"), *external),
        "external_image_metadata.glb": (
            _edit(_set("images", [{"uri": "http://169.254.169.254/latest/meta-data/iam"}])),
            *external,
        ),
        "data_uri_not_base64.glb": (external_uri_glb("data:application/octet-stream,AAAA"), *corrupt),
        "data_uri_bad_base64.glb": (external_uri_glb("data:application/octet-stream;base64,@@@@"), *corrupt),
        "data_uri_too_short.glb": (
            external_uri_glb("data:application/octet-stream;base64,AAAAAAAAAAAA"),
            *corrupt,
        ),
        "no_meshes.glb": (
            _edit(lambda d: (d.pop("meshes"), d["nodes"][0].pop("mesh"))),
            S,
            422,
            "shape_no_parts",
            "shape_no_parts",
        ),
        "no_nodes.glb": (
            _json_chunk(b'{"asset":{"version":"2.0"}}'),
            S,
            422,
            "shape_no_parts",
            "shape_no_parts",
        ),
        "points_only.glb": (
            _edit(_set("meshes.0.primitives.0.mode", 0)),
            S,
            422,
            "shape_empty",
            "shape_empty",
        ),
        "requires_unknown_extension.glb": (
            _edit(_set("extensionsRequired", ["EXT_mesh_gpu_instancing"])),
            S,
            422,
            "shape_unsupported",
            "shape_unsupported",
        ),
        "draco_bad_data.glb": (  # the "Draco stream" is the plain positions: only decoding can tell
            _edit(_draco_over_positions),
            J,
            202,
            "shape_decode_failed",
            "shape_decode_failed",
        ),
        "meshopt_bad_data.glb": (  # the "compressed" view is the plain positions
            _edit(_meshopt_over_positions),
            J,
            202,
            "shape_decode_failed",
            "shape_decode_failed",
        ),
        "unknown_category.glb": (
            _edit(
                lambda d: (
                    d["nodes"][0].update(name="thing"),
                    d["nodes"][0].pop("extras"),
                    d["meshes"][0].update(name="thing"),
                )
            ),
            J,
            202,
            "shape_unknown_category",
            "shape_unknown_category",
        ),
        "glb_zip_polyglot.glb": (good + _zip({"payload.txt": b"not a shape"}), *corrupt),
        "jpeg_glb_polyglot.glb": (jpeg + good, *not_glb),
        "zip_named_like_a.glb": (_zip({"model.glb": good}), *not_glb),
        "html_named_like_a.glb": (b"<html><body>glTF</body></html>", *not_glb),
    }


def photo_expectation(name: str, code: str) -> dict:
    """Where the API refuses a bad photo, with the test stack's limits (4 megapixels)."""
    if code == "photo_empty":
        return {"at": S, "status": 422, "code": code}
    if code == "photo_unsupported_format":
        return {"at": S, "status": 415, "code": code}
    if code == "photo_too_many_pixels":
        return {"at": S, "status": 422, "code": code}
    return {"at": J, "status": 202, "code": code}  # the pixels must be decoded to tell


def _request(name: str, status: int, code: str, field: str, *, photo=None, shape=None, options=None) -> dict:
    """One bad request: what it sends beside the bundled sample (``@good``) and the answer it must get."""
    shape_spec = {} if shape == "missing" else shape or {}
    case = {
        "name": name,
        "photo": {"file": "@good", **(photo or {})},
        "shape": {"file": "@good", **shape_spec},
    }
    if shape == "missing":
        del case["shape"]
    if options is not None:
        case["options"] = options
    case["expect"] = {"status": status, "code": code, "field": field}
    return case


def requests() -> list[dict]:
    """Bad requests built from the bundled sample and the corpus, with the answer each must get."""
    bad_name = (422, "invalid_filename")
    return [
        _request(
            "photo_sent_as_html", 415, "photo_unsupported_type", "photo", photo={"content_type": "text/html"}
        ),
        _request(
            "photo_sent_as_svg",
            415,
            "photo_unsupported_type",
            "photo",
            photo={"content_type": "image/svg+xml"},
        ),
        _request(
            "shape_sent_as_png", 415, "shape_unsupported_type", "shape", shape={"content_type": "image/png"}
        ),
        _request(
            "shape_sent_as_gltf_json",
            415,
            "shape_unsupported_type",
            "shape",
            shape={"content_type": "model/gltf+json"},
        ),
        _request("photo_too_large", 413, "upload_too_large", "photo", photo={"oversize": True}),
        _request("shape_too_large", 413, "upload_too_large", "shape", shape={"oversize": True}),
        _request("name_path_traversal", *bad_name, "shape", shape={"filename": "../../x.glb"}),
        _request("name_absolute_path", *bad_name, "photo", photo={"filename": "/etc/passwd"}),
        _request("name_backslash", *bad_name, "shape", shape={"filename": "..\\..\\x.glb"}),
        _request("name_newline", *bad_name, "photo", photo={"filename": "a.jpg\nFAKE LOG LINE"}),
        _request("name_nul", *bad_name, "shape", shape={"filename": "x.glb\x00.jpg"}),
        _request("name_bidi_override", *bad_name, "photo", photo={"filename": "chair\u202egpj.glb"}),
        _request("name_very_long", *bad_name, "shape", shape={"filename": "a" * 300 + ".glb"}),
        _request(
            "unicode_name_bad_shape",
            415,
            "shape_not_glb",
            "shape",
            shape={"file": "shapes/bad_magic.glb", "filename": "стул_椅子_🪑.glb"},
        ),
        _request("options_not_json", 422, "invalid_options", "options", options="{not json"),
        _request(
            "options_unknown_field", 422, "invalid_options", "options.__class__", options='{"__class__": 1}'
        ),
        _request(
            "callback_to_metadata",
            422,
            "callback_url_not_allowed",
            "options.callback_url",
            options='{"callback_url": "http://169.254.169.254/latest/meta-data"}',
        ),
        _request("missing_shape_field", 422, "invalid_request", "shape", shape="missing"),
    ]


def main() -> None:
    from tmt.shapes.glb_io import read_glb  # the seat every broken shape starts from must be valid

    OUT.mkdir(parents=True, exist_ok=True)
    SHAPES.mkdir(parents=True, exist_ok=True)
    (SHAPES / "good.glb").write_bytes(good_glb())
    assert read_glb(SHAPES / "good.glb").parts
    (SHAPES / "good.glb").unlink()
    files: dict[str, dict] = {}
    for name, (content, code) in sorted(photo_cases().items()):
        assert len(content) < 50_000, name
        (OUT / name).write_bytes(content)
        files[f"photos/{name}"] = {
            "role": "photo",
            "api": photo_expectation(name, code),
            "cli": {"exit": 2, "code": code},
        }
    for name, (content, at, status, api_code, cli_code) in sorted(shape_cases().items()):
        assert len(content) < 50_000, name
        (SHAPES / name).write_bytes(content)
        files[f"shapes/{name}"] = {
            "role": "shape",
            "api": {"at": at, "status": status, "code": api_code},
            "cli": {"exit": 2, "code": cli_code},
        }
    manifest = {"files": files, "requests": requests()}
    (ROOT / "manifest.json").write_text(
        json.dumps(manifest, indent=1, sort_keys=True, ensure_ascii=False) + "\n"
    )
    total = sum(f.stat().st_size for f in ROOT.rglob("*") if f.is_file())
    print(
        f"wrote {len(files)} files and {len(manifest['requests'])} requests to {ROOT} ({total / 1e3:.0f} KB)"
    )


if __name__ == "__main__":
    main()
