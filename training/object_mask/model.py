"""The object-mask head: a small feature-pyramid decoder over the material backbone's four maps."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

CHANNELS = (24, 40, 112, 320)  # the backbone's maps at strides 4, 8, 16 and 32
INPUT_NAMES = ("features_s4", "features_s8", "features_s16", "features_s32")
OUTPUT_NAMES = ("logits",)


class MaskDecoder(nn.Module):
    """Four maps -> (B, 1, 56, 56) object logits on the stride-4 grid.

    Deep to shallow: each level is upsampled and added to the next map's projection, then smoothed.
    The whole picture's pooled deep features are added first, so every cell knows what the
    picture's subject is, not only what is near it.
    """

    def __init__(self, width: int = 48) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, width, 1) for c in CHANNELS)
        self.context = nn.Linear(CHANNELS[-1], width)
        self.smooth = nn.ModuleList(
            nn.Sequential(nn.Conv2d(width, width, 3, padding=1), nn.ReLU(inplace=True)) for _ in CHANNELS
        )
        self.out = nn.Sequential(nn.Conv2d(width, width, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(width, 1, 1))

    def forward(self, s4: torch.Tensor, s8: torch.Tensor, s16: torch.Tensor, s32: torch.Tensor) -> torch.Tensor:
        maps = (s4, s8, s16, s32)
        x = self.lateral[3](s32) + self.context(s32.mean((2, 3)))[:, :, None, None]
        x = self.smooth[3](x)
        for level in (2, 1, 0):
            x = F.interpolate(x, size=maps[level].shape[-2:], mode="bilinear", align_corners=False)
            x = self.smooth[level](x + self.lateral[level](maps[level]))
        return self.out(x)
