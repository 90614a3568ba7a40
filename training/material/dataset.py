"""Material-prediction samples from a ``tmt data build`` directory.

One sample per (view, visible part): the view is cropped to a padded square around the object's
mask, resized to the network's input size, and the selected part's binary mask is added as a
fourth channel. Targets are the part's material id and material category index. Parts that share
a label id share their material (the builder assigns materials per label group); a label id whose
parts disagree would be ambiguous in a label render and is skipped.

:func:`prepare_input` is the inference-time preprocessing; the export sidecar describes it, and the
service must mirror it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from tmt.materials import CATEGORIES
from tmt.vision.crop import MARGIN, crop_resize, object_box

# RGB: ImageNet statistics (the convention the paper's backbone expects); mask channel {0, 1} -> {-1, 1}.
NORM_MEAN = (0.485, 0.456, 0.406, 0.5)
NORM_STD = (0.229, 0.224, 0.225, 0.5)
CUTOUT_FILL = 255  # an RGBA cut-out is composited over white before cropping
CROP_FILL = 0  # pixels of the square crop that fall outside the image


@dataclass(frozen=True)
class Sample:
    view: int  # index into the dataset's cached views
    label_id: int
    material_id: int
    category: int  # index into tmt.materials.CATEGORIES
    pixels: int  # visible part pixels at render resolution


def read_color(path: Path) -> np.ndarray:
    """Read a ``NN_color.png``; returns (h, w, 3) uint8 RGB, cut-outs composited over white."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"could not read {path}")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        rgb = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
        alpha = rgb[..., 3:4].astype(np.float32) / 255.0
        composite = rgb[..., :3].astype(np.float32) * alpha + CUTOUT_FILL * (1.0 - alpha)
        return np.clip(composite + 0.5, 0, 255).astype(np.uint8)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def normalise(rgb: np.ndarray, part_mask: np.ndarray) -> np.ndarray:
    """(..., S, S, 3) uint8 or float in [0, 1] RGB and (..., S, S) mask -> (..., 4, S, S) float32 network input."""
    rgb = rgb.astype(np.float32) / 255.0 if rgb.dtype == np.uint8 else rgb.astype(np.float32)
    x = np.concatenate([rgb, (part_mask > 0).astype(np.float32)[..., None]], axis=-1)  # (..., S, S, 4)
    x = (x - np.asarray(NORM_MEAN, np.float32)) / np.asarray(NORM_STD, np.float32)
    return np.ascontiguousarray(np.moveaxis(x, -1, -3))


def prepare_input(
    rgb: np.ndarray,
    part_mask: np.ndarray,
    object_mask: np.ndarray | None = None,
    *,
    size: int,
    padding: float,
) -> np.ndarray:
    """Inference preprocessing for one part.

    Parameters
    ----------
    rgb : (h, w, 3) uint8
        The photo (a cut-out already composited over white).
    part_mask : (h, w) bool or uint8
        The selected part.
    object_mask : (h, w) bool or uint8, optional
        The whole object; the crop is a square around it, with ``padding`` of the square's side
        left on each side (the framing of ``tmt.vision.crop``).
        Defaults to ``part_mask``.

    Returns
    -------
    (4, size, size) float32
    """
    box = object_box(object_mask if object_mask is not None else part_mask, padding)
    crop_rgb = crop_resize(rgb, box, size, fill=CROP_FILL)
    crop_mask = crop_resize((part_mask > 0).astype(np.uint8), box, size, nearest=True)
    return normalise(crop_rgb, crop_mask)


def _label_materials(assignment: dict) -> tuple[dict[int, tuple[int, int]], set[int]]:
    """label id -> (material id, category index) where all its parts agree; and the ids where they do not."""
    by_label: dict[int, set[tuple[int, int]]] = {}
    for part in assignment.values():
        entry = (int(part["material_id"]), CATEGORIES.index(part["material_category"]))
        by_label.setdefault(int(part["label_id"]), set()).add(entry)
    ambiguous = {k for k, v in by_label.items() if len(v) > 1}
    return {k: next(iter(v)) for k, v in by_label.items() if len(v) == 1}, ambiguous


class MaterialDataset(torch.utils.data.Dataset):
    """Samples of one split of a build directory, with views cropped once and cached in memory.

    ``batch(indices, rng)`` is the training path (augmentation drawn from ``rng``, so a step's batch
    is a function of the seed and the step, and a resumed run sees the same data);
    ``__getitem__`` (no augmentation unless ``augment``) serves evaluation and DataLoader use.
    """

    def __init__(
        self,
        data_dir: str | Path | list[str | Path],
        split: str,
        *,
        input_size: int,
        min_part_pixels: int = 32,
        padding: float = MARGIN,
        augment: bool = False,
        jitter: float = 0.05,
        seed: int = 0,
    ) -> None:
        # Several build directories (one per shape category) make one set: the material network is shared.
        self.data_dirs = [Path(d) for d in (data_dir if isinstance(data_dir, (list, tuple)) else [data_dir])]
        self.data_dir = self.data_dirs[0]
        self.split = split
        self.input_size = input_size
        self.min_part_pixels = min_part_pixels
        self.padding = padding
        self.augment = augment
        self.jitter = jitter
        self.seed = seed
        shape_dirs = []
        for directory in self.data_dirs:
            split_path = directory / "split.json"
            if not split_path.exists():
                raise FileNotFoundError(f"{split_path} not found: is {directory} a `tmt data build` directory?")
            shape_dirs += [directory / sid for sid in sorted(json.loads(split_path.read_text())[split])]
        self.shape_ids: list[str] = [d.name for d in shape_dirs]
        rgbs, labels, self.view_names, self.samples = [], [], [], []
        self.skipped_ambiguous = 0
        for shape_dir in shape_dirs:
            shape_id = shape_dir.name
            label_material, ambiguous = _label_materials(
                json.loads((shape_dir / "assignment.json").read_text())
            )
            for color_path in sorted(shape_dir.glob("*_color.png")):
                stem = color_path.name[: -len("_color.png")]
                label = cv2.imread(str(shape_dir / f"{stem}_label.png"), cv2.IMREAD_UNCHANGED)
                mask = cv2.imread(str(shape_dir / f"{stem}_mask.png"), cv2.IMREAD_UNCHANGED)
                if label is None or mask is None or not mask.any():
                    continue
                box = object_box(mask, padding)
                crop_label = crop_resize(label, box, input_size, nearest=True)
                ids, counts = np.unique(label, return_counts=True)
                view_samples = []
                for label_id, count in zip(ids.tolist(), counts.tolist()):
                    if label_id == 0 or count < min_part_pixels:
                        continue
                    if label_id not in label_material:
                        self.skipped_ambiguous += label_id in ambiguous
                        continue
                    if not (crop_label == label_id).any():
                        continue  # vanished in the downscale
                    material_id, category = label_material[label_id]
                    view_samples.append(Sample(len(rgbs), label_id, material_id, category, count))
                if not view_samples:
                    continue
                self.samples += view_samples
                rgbs.append(crop_resize(read_color(color_path), box, input_size, fill=CROP_FILL))
                labels.append(crop_label)
                self.view_names.append(f"{shape_id}/{stem}")
        s = input_size
        self.rgb = np.stack(rgbs) if rgbs else np.zeros((0, s, s, 3), np.uint8)  # (V, S, S, 3) uint8
        self.labels = np.stack(labels) if labels else np.zeros((0, s, s), np.uint8)  # (V, S, S) uint8
        self.material = np.array([x.material_id for x in self.samples], dtype=np.int64)
        self.category = np.array([x.category for x in self.samples], dtype=np.int64)

    def __len__(self) -> int:
        return len(self.samples)

    @property
    def materials_present(self) -> np.ndarray:
        return np.unique(self.material)

    def _sample_arrays(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        s = self.samples[i]
        return self.rgb[s.view], self.labels[s.view] == s.label_id

    def _augment(self, rgb: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
        """Horizontal flip of image and mask together; small brightness, contrast and saturation jitter."""
        if rng.random() < 0.5:
            rgb, mask = rgb[:, ::-1], mask[:, ::-1]
        x = rgb.astype(np.float32) / 255.0
        j = self.jitter
        if j > 0:
            brightness, contrast, saturation = rng.uniform(1.0 - j, 1.0 + j, size=3)
            x = x * brightness
            x = (x - x.mean()) * contrast + x.mean()
            gray = x @ np.asarray([0.299, 0.587, 0.114], np.float32)
            x = (x - gray[..., None]) * saturation + gray[..., None]
        return np.clip(x, 0.0, 1.0), mask

    def __getitem__(self, i: int):
        rgb, mask = self._sample_arrays(i)
        if self.augment:
            rgb, mask = self._augment(rgb, mask, np.random.default_rng([self.seed, i]))
        x = torch.from_numpy(normalise(rgb, mask))
        return x, int(self.material[i]), int(self.category[i])

    def batch(self, indices, rng: np.random.Generator | None = None):
        """Stack samples: returns x (B, 4, S, S) float32, material (B,) int64, category (B,) int64.

        Augmented when ``rng`` is given.
        """
        indices = np.asarray(indices, dtype=np.int64)
        rgbs, masks = [], []
        for i in indices.tolist():
            rgb, mask = self._sample_arrays(i)
            if rng is not None:
                rgb, mask = self._augment(rgb, mask, rng)
            rgbs.append(rgb)
            masks.append(mask)
        x = normalise(np.stack(rgbs), np.stack(masks))
        return (
            torch.from_numpy(x),
            torch.from_numpy(self.material[indices]),
            torch.from_numpy(self.category[indices]),
        )

    def indices_by_material(self) -> dict[int, np.ndarray]:
        order = np.argsort(self.material, kind="stable")
        mats, starts = np.unique(self.material[order], return_index=True)
        return {int(m): g for m, g in zip(mats, np.split(order, starts[1:]))}
