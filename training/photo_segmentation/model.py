"""The photo's part segmentation on the pretrained backbone's maps (the pipeline's third set of photo regions).

A feature-pyramid decoder: each of the four maps of ``models/material_backbone.onnx`` (strides 4 to 32,
ImageNet features the pipeline computes anyway) is projected to ``width`` channels, the coarse ones are
upsampled and added to the finer ones, two convolutions at stride 8 see the framed object's normalised
coordinates too (a part's label follows where it sits in the object: backs above seats, legs below) and
the sum at stride 4, through one 1 x 1 layer, gives one logit per label of the category (no background: the object mask decides
that). The backbone stays frozen, so training needs only its maps, computed once (``maps.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

MAP_CHANNELS = (24, 40, 112, 320)  # features_s4, s8, s16, s32


@dataclass(frozen=True)
class DecoderConfig:
    n_labels: int = 57
    width: int = 48
    output_size: int = 128  # the exported graph's logits are upsampled to the pipeline's region size

    def to_dict(self) -> dict:
        return asdict(self)


def _coordinates(x: torch.Tensor) -> torch.Tensor:
    """(B, 2, h, w) x and y in [-1, 1] over the framed image."""
    b, _, h, w = x.shape
    ys = torch.linspace(-1.0, 1.0, h, dtype=x.dtype).view(1, 1, h, 1).expand(b, 1, h, w)
    xs = torch.linspace(-1.0, 1.0, w, dtype=x.dtype).view(1, 1, 1, w).expand(b, 1, h, w)
    return torch.cat([xs, ys], 1)


def _upsample_to(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, size=ref.shape[-2:], mode="bilinear", align_corners=False)


def _conv(c_in: int, c_out: int, k: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, padding=k // 2, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class PartDecoder(nn.Module):
    """(s4, s8, s16, s32) backbone maps -> (B, n_labels, 56, 56) logits at stride 4 (label id = index + 1)."""

    def __init__(self, config: DecoderConfig) -> None:
        super().__init__()
        self.config = config
        w = config.width
        self.lateral = nn.ModuleList(nn.Conv2d(c, w, 1) for c in MAP_CHANNELS)
        self.mid = nn.Sequential(_conv(w + 2, w, 3), _conv(w, w, 3))
        self.fine = _conv(w, w, 1)  # a 3 x 3 here costs as much as the rest together
        self.head = nn.Conv2d(w, config.n_labels, 1)

    def forward(self, s4: torch.Tensor, s8: torch.Tensor, s16: torch.Tensor, s32: torch.Tensor) -> torch.Tensor:
        x = self.lateral[3](s32)
        x = _upsample_to(x, s16) + self.lateral[2](s16)
        x = _upsample_to(x, s8) + self.lateral[1](s8)
        x = self.mid(torch.cat([x, _coordinates(x)], 1))
        x = _upsample_to(x, s4) + self.lateral[0](s4)
        return self.head(self.fine(x))


class ExportedDecoder(nn.Module):
    """The decoder as the pipeline runs it: logits upsampled to ``output_size``."""

    def __init__(self, decoder: PartDecoder) -> None:
        super().__init__()
        self.decoder = decoder

    def forward(self, s4, s8, s16, s32):
        size = self.decoder.config.output_size
        return F.interpolate(self.decoder(s4, s8, s16, s32), size=(size, size), mode="bilinear", align_corners=False)
