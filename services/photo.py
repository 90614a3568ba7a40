"""The user's photo: loading it safely, separating the object, framing it for the networks.

A photo is untrusted input. It is identified by its magic bytes (not its name), its size
is read from the header and refused before anything is decoded (a few hundred bytes of
PNG can claim 100000 x 100000 pixels), and truncated data is an error, never a half-grey
picture. Whatever arrives (greyscale, palette, 16-bit, CMYK, an ICC profile, an EXIF
rotation, an animation) leaves as upright 8-bit sRGB plus an optional alpha.
"""

from __future__ import annotations

import io
import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from struct import error as struct_error  # PIL raises it on some malformed headers

import cv2
import numpy as np
from PIL import Image, ImageCms, ImageFile, ImageOps, UnidentifiedImageError

from services.object_mask import Objectness, separate_learned
from services.segment import _working_copy, separate_background, separate_centred
from tmt.errors import InputError
from tmt.vision.crop import CropBox, crop_resize, object_box

log = logging.getLogger(__name__)

MAX_PIXELS = 40_000_000
MAX_BYTES = 30_000_000
MIN_SIDE = 32  # px; below this there is no object to see
MIN_OBJECT_SHARE = 0.01  # a mask under this share of the image is no object
MAX_OBJECT_SHARE = 0.97  # a mask over this share is the whole picture, not an object
# The framed-object fallback's mask must look like an object inside the frame, not the frame itself.
CENTRED_MIN_SHARE = 0.05
CENTRED_MAX_SHARE = 0.9
# The colour separation is kept where the learned mask agrees with it (its edges are pixel-exact);
# below this IoU between the two the photo is a room, not a backdrop, and the learned mask wins.
AGREEMENT_IOU = 0.8
CUTOUT_FILL = 255  # the cut-out object is composited over white, as the training cut-outs are

ACCEPTED = "a JPEG, PNG or WebP image"
_PIL_FORMAT = {"jpeg": "JPEG", "png": "PNG", "webp": "WEBP"}
# Formats we recognise only to say what the file is: (magic, offset, what to call it).
_KNOWN_OTHERS = (
    (b"GIF87a", 0, "a GIF image"),
    (b"GIF89a", 0, "a GIF image"),
    (b"BM", 0, "a BMP image"),
    (b"II*\x00", 0, "a TIFF image"),
    (b"MM\x00*", 0, "a TIFF image"),
    (b"%PDF", 0, "a PDF document"),
    (b"glTF", 0, "a 3D model (GLB)"),
    (b"ftypheic", 4, "a HEIC photo (export it as JPEG)"),
    (b"ftypheix", 4, "a HEIC photo (export it as JPEG)"),
    (b"ftypmif1", 4, "a HEIF image (export it as JPEG)"),
    (b"ftypavif", 4, "an AVIF image"),
    (b"\x00\x00\x00\x0cjP  ", 0, "a JPEG 2000 image"),
    (b"\x00\x00\x01\x00", 0, "an icon file"),
    (b"PK\x03\x04", 0, "a ZIP archive"),
)

if ImageFile.LOAD_TRUNCATED_IMAGES:  # a global that someone may flip; it would let broken data through
    raise RuntimeError("PIL.ImageFile.LOAD_TRUNCATED_IMAGES must stay False for photo loading")


@dataclass(frozen=True)
class Photo:
    """A decoded photo.

    rgb : (h, w, 3) uint8 sRGB, upright (EXIF orientation applied).
    alpha : (h, w) uint8, or None when the image has no alpha channel or it is fully opaque.
    source : the name used in errors.
    """

    rgb: np.ndarray
    alpha: np.ndarray | None
    source: str

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.rgb.shape[1], self.rgb.shape[0]


@dataclass(frozen=True)
class PreparedPhoto:
    """What the networks get: the object cut out over white, in the object-centred square.

    rgb : (size, size, 3) uint8; mask : (size, size) bool; box : the crop in source pixels;
    full_mask : (h, w) bool, the object mask at the photo's resolution.
    mask_source : how the mask was found (``separate_object_with_source``).
    cutout : (h, w, 3) uint8, the cut-out at the photo's resolution, from which ``framed`` frames it at other sizes.
    """

    rgb: np.ndarray
    mask: np.ndarray
    box: CropBox
    full_mask: np.ndarray
    mask_source: str = "given"
    cutout: np.ndarray | None = field(default=None, repr=False, compare=False)
    _framed: dict = field(default_factory=dict, repr=False, compare=False)

    def framed(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb, mask) in the same square at ``size`` px: the material head reads texture at a finer frame than
        the pose and translation networks need (the photo's own pixels, not ``rgb`` scaled up)."""
        if size == self.rgb.shape[0] or self.cutout is None:
            return self.rgb, self.mask
        if size not in self._framed:
            self._framed[size] = (
                crop_resize(self.cutout, self.box, size, fill=CUTOUT_FILL),
                crop_resize(self.full_mask.astype(np.uint8), self.box, size, nearest=True).astype(bool),
            )
        return self._framed[size]


def _sniff(data: bytes) -> str | None:
    """'jpeg', 'png' or 'webp' from the magic bytes, else None."""
    if data.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "webp"
    return None


def _describe(data: bytes) -> str:
    """What an unsupported file looks like, in words."""
    for magic, offset, what in _KNOWN_OTHERS:
        if data[offset : offset + len(magic)] == magic:
            return what
    head = data[:512].lstrip(b"\xef\xbb\xbf").lstrip()
    if head[:5].lower() in (b"<?xml", b"<svg ") or b"<svg" in head.lower():
        return "an SVG drawing"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "not an image"
    return "a text file"


def _read(source: str | Path | bytes, name: str, max_bytes: int) -> bytes:
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    else:
        path = Path(source)
        try:
            if not path.is_file():
                raise InputError(
                    name, "photo_unreadable", f"{path.name}: the file does not exist or is not a file"
                )
            if path.stat().st_size > max_bytes:
                raise InputError(
                    name, "photo_too_large_file", _too_large(path.name, path.stat().st_size, max_bytes)
                )
            data = path.read_bytes()
        except OSError as error:
            raise InputError(
                name, "photo_unreadable", f"{path.name}: the file could not be read ({error.strerror})"
            )
    label = _label(source, name)
    if not data:
        raise InputError(name, "photo_empty", f"{label} is empty (zero bytes)")
    if len(data) > max_bytes:
        raise InputError(name, "photo_too_large_file", _too_large(label, len(data), max_bytes))
    return data


def _too_large(label: str, size: int, max_bytes: int) -> str:
    return f"{label} is {size / 1e6:.1f} MB; photos up to {max_bytes / 1e6:.0f} MB are accepted"


def _too_many(label: str, size: tuple[int, int] | None, max_pixels: int) -> str:
    limit = f"photos up to {max_pixels / 1e6:g} megapixels are accepted"
    if size is None:
        return f"{label} claims far more pixels than any photo has; {limit}"
    width, height = size
    return f"{label} is {width} x {height} pixels ({width * height / 1e6:.0f} megapixels); {limit}"


def _label(source: str | Path | bytes, name: str) -> str:
    """How the messages name the file: its file name, else the name given."""
    return Path(source).name if isinstance(source, (str, Path)) else name


def _to_srgb(image: Image.Image) -> Image.Image:
    """Apply an embedded ICC profile (wide-gamut phone photos, CMYK print files); best effort."""
    icc = image.info.get("icc_profile")
    if not icc or image.mode not in ("RGB", "RGBA", "CMYK", "L", "LA"):
        return image
    try:
        source = ImageCms.ImageCmsProfile(io.BytesIO(icc))
        mode = "RGBA" if image.mode in ("RGBA", "LA") else "RGB"
        if image.mode == "LA":
            image = image.convert("RGBA")
            mode = "RGBA"
        return ImageCms.profileToProfile(image, source, ImageCms.createProfile("sRGB"), outputMode=mode)
    except (ImageCms.PyCMSError, OSError, ValueError, TypeError) as error:
        log.debug("ignoring an unusable ICC profile: %s", error)
        return image


def _to_arrays(image: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    """Any PIL mode -> (h, w, 3) uint8 RGB and (h, w) uint8 alpha or None."""
    mode = image.mode
    if mode in ("I;16", "I;16L", "I;16B", "I;16N", "I", "F"):
        # 16-bit greyscale: PIL's own convert("L") clips at 255 instead of scaling.
        values = np.asarray(image).astype(np.float64)
        if mode != "F":
            values = values / 257.0
        grey = np.clip(values + 0.5, 0, 255).astype(np.uint8)
        return np.repeat(grey[..., None], 3, axis=2), None
    has_alpha = mode in ("RGBA", "LA", "PA", "RGBa", "La") or (mode == "P" and "transparency" in image.info)
    if mode == "L" and "transparency" in image.info:
        has_alpha = True
    if has_alpha:
        rgba = np.asarray(image.convert("RGBA"))
        alpha = np.ascontiguousarray(rgba[..., 3])
        return np.ascontiguousarray(rgba[..., :3]), (None if alpha.min() == 255 else alpha)
    return np.ascontiguousarray(np.asarray(image.convert("RGB"))), None


def load_photo(
    source: str | Path | bytes,
    *,
    name: str | None = None,
    max_pixels: int = MAX_PIXELS,
    max_bytes: int = MAX_BYTES,
) -> Photo:
    """Read and decode a JPEG, PNG or WebP photo.

    Parameters
    ----------
    source : a path, or the file's bytes (an upload).
    name : how errors name the input; defaults to the path, or ``"photo"`` for bytes.
    max_pixels : width * height above this is refused from the header, before decoding.
    max_bytes : files above this are refused before they are read.

    Raises
    ------
    InputError
        ``photo_unreadable``, ``photo_empty``, ``photo_too_large_file``, ``photo_unsupported_format``,
        ``photo_too_many_pixels``, ``photo_corrupt``, ``photo_too_small``.
    """
    if name is None:
        name = str(source) if isinstance(source, (str, Path)) else "photo"
    data = _read(source, name, max_bytes)
    label = _label(source, name)
    kind = _sniff(data)
    if kind is None:
        raise InputError(name, "photo_unsupported_format", f"{label} is {_describe(data)}; upload {ACCEPTED}")

    corrupt = f"{label} is damaged or incomplete and cannot be decoded as a {kind.upper()} image"
    with warnings.catch_warnings():
        # We check the pixel count ourselves, against our own limit; PIL's warning is noise.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            # Lazy: reads the header only. formats= stops PIL from guessing another decoder.
            image = Image.open(io.BytesIO(data), formats=[_PIL_FORMAT[kind]])
            width, height = image.size
        except Image.DecompressionBombError:  # PIL's own, higher limit: its check runs in open()
            raise InputError(name, "photo_too_many_pixels", _too_many(label, None, max_pixels))
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError, EOFError, struct_error):
            raise InputError(name, "photo_corrupt", corrupt)
        if width * height > max_pixels:
            raise InputError(name, "photo_too_many_pixels", _too_many(label, (width, height), max_pixels))
        if min(width, height) < MIN_SIDE:
            raise InputError(
                name,
                "photo_too_small",
                f"{label} is only {width} x {height} pixels; a photo needs at least {MIN_SIDE} pixels on each side",
            )
        try:
            image.seek(0)  # animations: the first frame
            image.load()
            image = ImageOps.exif_transpose(image) or image
        except Image.DecompressionBombError:
            raise InputError(name, "photo_too_many_pixels", _too_many(label, None, max_pixels))
        except (OSError, SyntaxError, ValueError, EOFError, struct_error, MemoryError):
            raise InputError(name, "photo_corrupt", corrupt)
    rgb, alpha = _to_arrays(_to_srgb(image))
    return Photo(rgb=rgb, alpha=alpha, source=name)


def _check_area(photo: Photo, mask: np.ndarray) -> np.ndarray:
    share = float(mask.mean())
    if not MIN_OBJECT_SHARE <= share <= MAX_OBJECT_SHARE:
        label = Path(photo.source).name or photo.source
        why = (
            "nothing stands out from it"
            if share < MIN_OBJECT_SHARE
            else "the whole picture looks like one object"
        )
        raise InputError(
            photo.source,
            "photo_no_object",
            f"{label}: could not separate an object from the background ({why}); "
            "use a photo of the piece on a plain background, or a PNG cut-out with transparency",
        )
    return mask


def separate_object(photo: Photo, objectness: Objectness | None = None) -> np.ndarray:
    """The object's mask: the alpha cut-out where there is one, else separated from the background.

    objectness : the learned object mask (``services.object_mask.objectness``); without it only the
    colour separation runs.

    Returns (h, w) bool. Raises ``InputError(photo.source, "photo_no_object", ...)`` when the
    mask covers under 1 % or over 97 % of the picture.
    """
    return separate_object_with_source(photo, objectness)[0]


def separate_object_with_source(photo: Photo, objectness: Objectness | None = None) -> tuple[np.ndarray, str]:
    """``separate_object``'s mask and how it was found: ``alpha`` (the file's cut-out), ``colour`` (the
    colour separation, kept where the learned mask agrees), ``learned`` (the object mask network) or
    ``centred`` (GrabCut from a rectangle inside the frame)."""
    if photo.alpha is not None:
        cutout = photo.alpha > 127
        if cutout.mean() <= MAX_OBJECT_SHARE:
            return _check_area(photo, cutout), "alpha"
        # Nearly opaque (say, transparent rounded corners): not a cut-out, separate it as a photo.
        weight = photo.alpha[..., None].astype(np.float32) / 255.0
        rgb = (photo.rgb * weight + CUTOUT_FILL * (1.0 - weight) + 0.5).astype(np.uint8)
        return _separate_photo(photo, rgb, objectness)
    return _separate_photo(photo, photo.rgb, objectness)


def _shrunk(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if mask.shape == shape:
        return mask
    return cv2.resize(mask.astype(np.uint8), (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST).astype(bool)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _separate_photo(photo: Photo, rgb: np.ndarray, objectness: Objectness | None) -> tuple[np.ndarray, str]:
    """Background separation, then, where the border was not background (the object fills the
    frame or stands in a busy room), the learned mask or the framed-object fallback before refusing."""
    mask = separate_background(rgb)
    plausible = MIN_OBJECT_SHARE <= float(mask.mean()) <= MAX_OBJECT_SHARE
    if objectness is not None:
        # At the separation's working size: the network's grid is 56 cells across, the full photo adds only resizing.
        probability = objectness(_working_copy(rgb))
        if plausible and _iou(_shrunk(mask, probability.shape), probability > 0.5) >= AGREEMENT_IOU:
            return mask, "colour"
        learned = separate_learned(rgb, probability)
        if MIN_OBJECT_SHARE <= float(learned.mean()) <= MAX_OBJECT_SHARE:
            return learned, "learned"
    if plausible:
        return mask, "colour"
    centred = separate_centred(rgb)
    if centred is not None and CENTRED_MIN_SHARE <= float(centred.mean()) <= CENTRED_MAX_SHARE:
        return centred, "centred"
    return _check_area(photo, mask), "colour"


def prepare_photo(photo: Photo, mask: np.ndarray, size: int, mask_source: str = "given") -> PreparedPhoto:
    """Cut the object out over white and frame it in the object-centred square of ``size`` px.

    mask : (h, w) bool, from ``separate_object``.
    """
    mask = np.asarray(mask, bool)
    weight = mask.astype(np.float32)
    if photo.alpha is not None:
        # Keep the cut-out's soft edge: its alpha, within a pixel of the mask.
        near = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        weight = np.where(near, photo.alpha.astype(np.float32) / 255.0, 0.0)
    weight = weight[..., None]
    cutout = (photo.rgb.astype(np.float32) * weight + CUTOUT_FILL * (1.0 - weight) + 0.5).astype(np.uint8)
    box = object_box(mask)
    # Outside the photo is background too, so the square is padded with the same white.
    rgb = crop_resize(cutout, box, size, fill=CUTOUT_FILL)
    crop_mask = crop_resize(mask.astype(np.uint8), box, size, nearest=True).astype(bool)
    return PreparedPhoto(rgb=rgb, mask=crop_mask, box=box, full_mask=mask, mask_source=mask_source, cutout=cutout)
