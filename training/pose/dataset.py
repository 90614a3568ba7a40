"""Pose samples from ``tmt data build`` directories: one per view, the object-centred crop and its camera.

The framing is the inference pipeline's: a cut-out (RGBA view) is composited over white, the image is
cut to :func:`tmt.vision.crop.object_box` of the object's mask (margin ``tmt.vision.crop.MARGIN``),
padded with :data:`CROP_FILL` where the square leaves the image, and resized to the input size.
:func:`prepare_input` is that preprocessing; the export sidecar describes it.

Augmentation (training only; a step's batch is a function of the seed and the step):

* a horizontal flip with the azimuth negated (the left-right mirror of the pose: a flipped view of
  a shape is the view from ``-azimuth`` of its mirror image), against the mirror failure;
* a small jitter of the crop window's position and side (a real mask's box is never exact);
* colour jitter: brightness, contrast, saturation, gamma.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from tmt.vision.crop import MARGIN, CropBox, crop_resize, object_box

NORM_MEAN = (0.485, 0.456, 0.406)  # RGB, ImageNet statistics
NORM_STD = (0.229, 0.224, 0.225)
CUTOUT_FILL = 255  # RGBA cut-outs are composited over white, as the pipeline does
CROP_FILL = 255  # pixels of the square crop that fall outside the image
CONTEXT = 0.125  # training crops keep this share of the input size around the window, for box jitter


def read_color(path: str | Path) -> np.ndarray:
    """Read a ``NN_color.png``: (h, w, 3) uint8 RGB, an RGBA cut-out composited over white."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"could not read {path}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        rgba = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
        return composite_white(rgba)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def composite_white(rgba: np.ndarray) -> np.ndarray:
    """(h, w, 4) uint8 straight-alpha RGBA -> (h, w, 3) uint8 RGB over white."""
    alpha = rgba[..., 3:4].astype(np.float32) / 255.0
    rgb = rgba[..., :3].astype(np.float32) * alpha + CUTOUT_FILL * (1.0 - alpha)
    return np.clip(rgb + 0.5, 0, 255).astype(np.uint8)


def normalise(rgb: np.ndarray) -> np.ndarray:
    """(..., S, S, 3) uint8 RGB -> (..., 3, S, S) float32 network input."""
    x = rgb.astype(np.float32) / 255.0
    x = (x - np.asarray(NORM_MEAN, np.float32)) / np.asarray(NORM_STD, np.float32)
    return np.ascontiguousarray(np.moveaxis(x, -1, -3))


def crop_view(rgb: np.ndarray, mask: np.ndarray, size: int, margin: float = MARGIN) -> np.ndarray:
    """(h, w, 3) uint8 RGB and (h, w) object mask -> (size, size, 3) uint8 object-centred crop."""
    return crop_resize(rgb, object_box(mask > 0, margin), size, fill=CROP_FILL)


def prepare_input(rgb: np.ndarray, mask: np.ndarray, size: int, margin: float = MARGIN) -> np.ndarray:
    """Inference preprocessing for one photo.

    Parameters
    ----------
    rgb : (h, w, 3) uint8
        The photo in RGB (a cut-out already composited over white, see :func:`composite_white`).
    mask : (h, w) bool or uint8
        The object's mask (a cut-out's alpha > 0).

    Returns
    -------
    (1, 3, size, size) float32, the network's ``image`` input.
    """
    return normalise(crop_view(rgb, mask, size, margin))[None]


def _context_box(box: CropBox, size: int, context_px: int) -> CropBox:
    """``box`` grown so that, resized to ``size + 2 context_px``, its centre ``size`` pixels are ``box``."""
    scale = box.side / size
    pad = round(context_px * scale)
    return CropBox(box.x0 - pad, box.y0 - pad, box.side + 2 * pad)


@dataclass(frozen=True)
class View:
    name: str  # "<data dir name>/<shape id>/<view stem>"
    category: str
    azimuth_deg: float
    elevation_deg: float
    fov_deg: float
    distance: float
    background: str


def build_dirs(paths) -> list[Path]:
    """Build directories among ``paths``: each path is one (holds ``split.json``) or holds several."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    dirs: list[Path] = []
    for path in map(Path, paths):
        if (path / "split.json").exists():
            dirs.append(path)
            continue
        found = sorted(p.parent for p in path.glob("*/split.json"))
        if not found:
            raise FileNotFoundError(
                f"no split.json in {path} or its subdirectories: not a `tmt data build` directory"
            )
        dirs += found
    return dirs


def _category(data_dir: Path) -> str:
    manifest = data_dir / "manifest.json"
    if manifest.exists():
        return str(json.loads(manifest.read_text()).get("config", {}).get("category", "unknown"))
    return "unknown"


class PoseDataset(torch.utils.data.Dataset):
    """One split of one or several build directories, cropped once and held in memory (uint8).

    ``images`` (N, S, S, 3) are the exact inference framing; with ``augment`` the dataset also keeps
    ``context`` crops (N, S + 2c, S + 2c, 3) from which :meth:`batch` cuts jittered windows.
    """

    def __init__(
        self,
        data_dirs,
        split: str,
        *,
        input_size: int,
        margin: float = MARGIN,
        augment: bool = False,
        flip: float = 0.5,
        box_jitter: float = 0.04,
        colour_jitter: float = 0.2,
        max_views: int | None = None,
    ) -> None:
        self.data_dirs = build_dirs(data_dirs)
        self.split, self.input_size, self.margin = split, input_size, margin
        self.augment, self.flip, self.box_jitter, self.colour_jitter = (
            augment,
            flip,
            box_jitter,
            colour_jitter,
        )
        self.context_px = round(CONTEXT * input_size) if augment else 0
        images, context, self.views = [], [], []
        for data_dir, category, shape_id, camera_path in self._view_files():
            if max_views is not None and len(self.views) >= max_views:
                break
            stem = camera_path.name[: -len("_camera.json")]
            mask = cv2.imread(str(data_dir / shape_id / f"{stem}_mask.png"), cv2.IMREAD_GRAYSCALE)
            if mask is None or not mask.any():
                continue
            rgb = read_color(data_dir / shape_id / f"{stem}_color.png")
            record = json.loads(camera_path.read_text())
            cam = record["camera"]
            box = object_box(mask > 0, margin)
            images.append(crop_resize(rgb, box, input_size, fill=CROP_FILL))
            if augment:
                size = input_size + 2 * self.context_px
                context.append(
                    crop_resize(rgb, _context_box(box, input_size, self.context_px), size, fill=CROP_FILL)
                )
            self.views.append(
                View(
                    f"{data_dir.name}/{shape_id}/{stem}",
                    category,
                    float(cam["azimuth_deg"]),
                    float(cam["elevation_deg"]),
                    float(cam["fov_deg"]),
                    float(cam["distance"]),
                    str(record.get("background", "")),
                )
            )
        s = input_size
        self.images = np.stack(images) if images else np.zeros((0, s, s, 3), np.uint8)
        self.context = np.stack(context) if context else None
        self.azimuth = np.array([v.azimuth_deg for v in self.views], np.float32)
        self.elevation = np.array([v.elevation_deg for v in self.views], np.float32)
        self.fov = np.array([v.fov_deg for v in self.views], np.float32)

    def _view_files(self):
        for data_dir in self.data_dirs:
            category = _category(data_dir)
            for shape_id in sorted(json.loads((data_dir / "split.json").read_text())[self.split]):
                for camera_path in sorted((data_dir / shape_id).glob("*_camera.json")):
                    yield data_dir, category, shape_id, camera_path

    def __len__(self) -> int:
        return len(self.views)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        x, targets = self.batch([index])
        return x[0], {k: v[0] for k, v in targets.items()}

    def targets(self, indices, flipped: np.ndarray | None = None) -> dict[str, torch.Tensor]:
        indices = np.asarray(indices)
        azimuth = self.azimuth[indices].astype(np.float32)
        if flipped is not None:
            azimuth = np.where(flipped, -azimuth, azimuth)
        return {
            "azimuth_deg": torch.from_numpy(azimuth),
            "elevation_deg": torch.from_numpy(self.elevation[indices]),
            "fov_deg": torch.from_numpy(self.fov[indices]),
        }

    def batch(
        self, indices, rng: np.random.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(B, 3, S, S) float32 inputs and targets; augmented when ``rng`` is given and ``augment`` is on."""
        indices = np.asarray(indices, dtype=np.int64)
        if rng is None or not self.augment:
            return torch.from_numpy(normalise(self.images[indices])), self.targets(indices)
        assert self.context is not None
        s, c, n = self.input_size, self.context_px, len(indices)
        crops = np.empty((n, s, s, 3), np.uint8)
        side = s * np.exp(rng.uniform(-1.0, 1.0, n) * self.box_jitter)  # window side in context pixels
        shift = rng.uniform(-1.0, 1.0, (n, 2)) * self.box_jitter * s
        for i, index in enumerate(indices):  # per-view crops: B small cv2 calls, not a pixel loop
            half = min(side[i] / 2.0, s / 2.0 + c)
            cx = np.clip(c + s / 2.0 + shift[i, 0], half, s + 2 * c - half)
            cy = np.clip(c + s / 2.0 + shift[i, 1], half, s + 2 * c - half)
            # Affine map of the window onto the output grid (sub-pixel, one resampling).
            # Pixel centres: output x maps to (x + 0.5) k - 0.5 + (cx - half); no jitter is the identity shift c.
            k = 2.0 * half / s
            ox, oy = cx - half + 0.5 * k - 0.5, cy - half + 0.5 * k - 0.5
            matrix = np.array([[k, 0.0, ox], [0.0, k, oy]], np.float64)
            crops[i] = cv2.warpAffine(
                self.context[index],
                matrix,
                (s, s),
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
        flipped = rng.random(n) < self.flip
        crops[flipped] = crops[flipped][:, :, ::-1]
        x = torch.from_numpy(crops).float().div_(255.0)  # (B, S, S, 3)
        x = colour_jitter(x, rng, self.colour_jitter)
        mean, std = torch.tensor(NORM_MEAN), torch.tensor(NORM_STD)
        x = ((x - mean) / std).permute(0, 3, 1, 2).contiguous()  # (B, 3, S, S)
        return x, self.targets(indices, flipped)


def colour_jitter(x: torch.Tensor, rng: np.random.Generator, strength: float) -> torch.Tensor:
    """(B, S, S, 3) float RGB in [0, 1] -> jittered: per-image brightness, contrast, saturation and gamma."""
    if strength <= 0:
        return x
    n = x.shape[0]

    def factors(scale: float) -> torch.Tensor:
        return torch.from_numpy(np.exp(rng.uniform(-scale, scale, n)).astype(np.float32)).view(n, 1, 1, 1)

    x = x * factors(strength)  # brightness
    grey = x.mean(dim=-1, keepdim=True)  # (B, S, S, 1)
    x = grey + (x - grey) * factors(strength * 1.5)  # saturation
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = mean + (x - mean) * factors(strength)  # contrast
    return x.clamp_(0.0, 1.0).pow_(factors(strength))  # gamma
