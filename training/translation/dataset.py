"""Translation quadruples (O_c, O_s, P_c, P_s) from a ``tmt data pairs`` directory, held in memory as uint8.

Images enter the network in [-1, 1] (``(x / 255 - 0.5) / 0.5``); the projection as a one-hot over
the category's label ids 0..L (0 = background). :func:`prepare_exemplar` and :func:`onehot` are the
inference-time preprocessing; the export sidecar describes them and the service must mirror them.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

NORM_MEAN = (0.5, 0.5, 0.5)
NORM_STD = (0.5, 0.5, 0.5)


def read_rgb(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise OSError(f"could not read {path}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_gray(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"could not read {path}")
    return image


def prepare_exemplar(rgb: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 sRGB -> (B, 3, H, W) float32 in [-1, 1]."""
    x = torch.as_tensor(rgb).permute(0, 3, 1, 2).float() / 255.0
    return (x - 0.5) / 0.5


def to_uint8(x: torch.Tensor) -> np.ndarray:
    """(B, 3, H, W) in [-1, 1] -> (B, H, W, 3) uint8."""
    return ((x.detach().clamp(-1, 1) * 0.5 + 0.5) * 255.0 + 0.5).byte().permute(0, 2, 3, 1).cpu().numpy()


def onehot(labels: np.ndarray | torch.Tensor, n_classes: int) -> torch.Tensor:
    """(B, H, W) integer label ids -> (B, n_classes, H, W) float32 one-hot."""
    lab = torch.as_tensor(labels).long().clamp(0, n_classes - 1)
    return F.one_hot(lab, n_classes).permute(0, 3, 1, 2).float()


class PairsDataset:
    """One split of a pairs directory.

    Arrays (N = pairs): ``p_c``, ``o_c`` (N, S, S, 3) uint8; ``p_s``, ``o_s`` (N, S, S) uint8 label ids.
    """

    def __init__(self, data_dir: str | Path, split: str, *, size: int | None = None) -> None:
        self.data_dir = Path(data_dir)
        split_file = self.data_dir / "split.json"
        if not split_file.exists():
            raise FileNotFoundError(f"{split_file} missing: is {self.data_dir} a `tmt data pairs` directory?")
        self.ids: list[str] = json.loads(split_file.read_text())[split]
        manifest = json.loads((self.data_dir / "manifest.json").read_text())
        self.category: str = manifest["config"]["category"]
        self.size = int(size or manifest["config"]["size"])
        p_c, p_s, o_c, o_s = [], [], [], []
        for pid in self.ids:
            d = self.data_dir / pid
            p_c.append(self._fit(read_rgb(d / "P_c.png")))
            o_c.append(self._fit(read_rgb(d / "O_c.png")))
            p_s.append(self._fit(read_gray(d / "P_s.png"), nearest=True))
            o_s.append(self._fit(read_gray(d / "O_s.png"), nearest=True))
        s = self.size
        self.p_c = np.stack(p_c) if p_c else np.zeros((0, s, s, 3), np.uint8)
        self.o_c = np.stack(o_c) if o_c else np.zeros((0, s, s, 3), np.uint8)
        self.p_s = np.stack(p_s) if p_s else np.zeros((0, s, s), np.uint8)
        self.o_s = np.stack(o_s) if o_s else np.zeros((0, s, s), np.uint8)

    def _fit(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        if image.shape[0] == self.size:
            return image
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
        return cv2.resize(image, (self.size, self.size), interpolation=interp)

    def __len__(self) -> int:
        return len(self.ids)

    def batch(
        self, indices: np.ndarray, n_classes: int, rng: np.random.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """Tensors for ``indices``; with ``rng``, the exemplar and the target are each mirrored at random.

        Returns ``p_c``, ``o_c`` (B, 3, S, S) in [-1, 1], ``p_s``, ``o_s`` (B, S, S) int64,
        ``o_onehot`` (B, n_classes, S, S).
        """
        p_c, p_s = self.p_c[indices], self.p_s[indices]
        o_c, o_s = self.o_c[indices], self.o_s[indices]
        if rng is not None:
            # Mirroring one side of a pair changes the correspondence, not the labels' meaning
            # (PartNet labels do not distinguish left from right).
            flip_p = rng.random(len(indices)) < 0.5
            flip_o = rng.random(len(indices)) < 0.5
            p_c, p_s = (
                np.where(flip_p[:, None, None, None], p_c[:, :, ::-1], p_c),
                np.where(flip_p[:, None, None], p_s[:, :, ::-1], p_s),
            )
            o_c, o_s = (
                np.where(flip_o[:, None, None, None], o_c[:, :, ::-1], o_c),
                np.where(flip_o[:, None, None], o_s[:, :, ::-1], o_s),
            )
        o_s_t = torch.from_numpy(np.ascontiguousarray(o_s)).long()
        return {
            "p_c": prepare_exemplar(np.ascontiguousarray(p_c)),
            "o_c": prepare_exemplar(np.ascontiguousarray(o_c)),
            "p_s": torch.from_numpy(np.ascontiguousarray(p_s)).long(),
            "o_s": o_s_t,
            "o_onehot": onehot(o_s_t, n_classes),
        }
