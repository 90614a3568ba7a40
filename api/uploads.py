"""Checks on an upload that are cheap enough to answer at once with a 4xx: the file name, the declared
type, the size, the magic bytes, a photo's pixel count from its header, and a GLB's whole structure
(chunks, JSON, external URIs, node graph, face count, accessor bounds: ``tmt.shapes.glb_io.check_glb``,
no geometry decoded). The worker checks the rest with the pipeline's own error codes: decoding the
photo's pixels (``photo_corrupt``, ``photo_no_object``), the GLB's vertex and index values
(``shape_non_finite``, ``shape_corrupt``), its Draco or meshopt data (``shape_decode_failed``) and the
category."""

from __future__ import annotations

import io
import unicodedata
import warnings

from fastapi import UploadFile

from api.errors import ApiError

PHOTO_TYPES = {"image/jpeg", "image/png", "image/webp"}
SHAPE_TYPES = {"model/gltf-binary"}
GENERIC_TYPES = {"", "application/octet-stream", "binary/octet-stream"}
MAX_FILENAME_BYTES = 255  # what file systems allow for one name


def check_filename(upload: UploadFile, field: str) -> str:
    """The upload's file name, if it is a plain name: no directories, no control characters, not too long.

    The name is only a label (files are stored under fixed names), but it is echoed in job JSON, error
    messages and logs, and a client that sends ``../../x.glb`` or a newline is not a browser or curl.
    Unicode names are fine.
    """
    name = upload.filename or ""
    why = None
    if any(unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") for c in name):
        why = "contains control characters"
    elif "/" in name or "\\" in name or name in (".", ".."):
        why = "is a path, not a file name"
    elif len(name.encode("utf-8")) > MAX_FILENAME_BYTES:
        why = f"is longer than {MAX_FILENAME_BYTES} bytes"
    if why:
        raise ApiError(422, "invalid_filename", f"{field}'s file name {name[:60]!r} {why}", field)
    return name


async def read_limited(upload: UploadFile, field: str, max_bytes: int) -> bytes:
    data = await upload.read(max_bytes + 1)  # from memory, or in a thread once spooled to disk
    if len(data) > max_bytes:
        raise ApiError(
            413, "upload_too_large", f"{field} is larger than the limit of {max_bytes / 1e6:g} MB", field
        )
    if not data:
        raise ApiError(422, f"{field}_empty", f"{field} is empty (zero bytes)", field)
    return data


def photo_kind(data: bytes) -> str | None:
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "webp"
    return None


async def check_photo(upload: UploadFile, max_bytes: int, max_pixels: int) -> bytes:
    declared = (upload.content_type or "").split(";")[0].strip().lower()
    if declared not in PHOTO_TYPES | GENERIC_TYPES:
        raise ApiError(
            415,
            "photo_unsupported_type",
            f"photo was sent as {declared}; send a JPEG, PNG or WebP image",
            "photo",
        )
    data = await read_limited(upload, "photo", max_bytes)
    kind = photo_kind(data)
    if kind is None:
        raise ApiError(415, "photo_unsupported_format", "photo is not a JPEG, PNG or WebP image", "photo")
    # The header alone gives the size: a decompression bomb is refused before anything decodes it.
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            width, height = Image.open(io.BytesIO(data)).size
    except Image.DecompressionBombError:
        width, height = max_pixels + 1, 1
    except (OSError, ValueError, SyntaxError, EOFError):  # a damaged header: the worker reports photo_corrupt
        return data
    if width * height > max_pixels:
        raise ApiError(
            422,
            "photo_too_many_pixels",
            f"photo is {width} x {height} pixels; photos up to {max_pixels / 1e6:g} megapixels are accepted",
            "photo",
        )
    return data


async def check_shape(upload: UploadFile, max_bytes: int, max_faces: int) -> bytes:
    declared = (upload.content_type or "").split(";")[0].strip().lower()
    if declared not in SHAPE_TYPES | GENERIC_TYPES:
        raise ApiError(
            415, "shape_unsupported_type", f"shape was sent as {declared}; send a binary glTF (.glb)", "shape"
        )
    data = await read_limited(upload, "shape", max_bytes)
    if data[:4] != b"glTF":
        raise ApiError(415, "shape_not_glb", "shape is not a binary glTF (.glb) file", "shape")
    from tmt.errors import InputError
    from tmt.shapes.glb_io import check_glb

    try:
        check_glb(data, "shape", max_faces=max_faces)
    except InputError as err:
        raise ApiError(422, err.code, f"shape: {err.message}", "shape") from None
    return data
