"""Write the corpus of bad photos under ``tests/data/bad/photos/`` and its ``manifest.json``.

Every file is small (well under 50 KB) and made from scratch, so the script is the record
of what each one is: ``.venv/bin/python tests/data/make_bad_photos.py``. The manifest maps
each file to the ``InputError`` code that loading it (and separating its object) must raise.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from pathlib import Path

import numpy as np
from PIL import Image

OUT = Path(__file__).resolve().parent / "bad" / "photos"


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


def cases() -> dict[str, tuple[bytes, str]]:
    """file name -> (content, expected error code)."""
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
    }


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for name, (content, code) in sorted(cases().items()):
        assert len(content) < 50_000, name
        (OUT / name).write_bytes(content)
        manifest[name] = code
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    print(f"wrote {len(manifest)} files to {OUT}")


if __name__ == "__main__":
    main()
