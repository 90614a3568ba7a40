"""The exemplar segmentation network of the PhotoShape+ baseline (paper section 5, "Baseline methods").

The paper's PhotoShape+ segments the photo with DeepLabv3+ and predicts a material per segment. Here a
small U-Net (three levels, instance norm, leaky ReLU) takes the object-framed photo over white and
gives per-pixel logits over the category's labels (0 = background). It exists only to be compared
against: the product's pipeline never uses it. No pretrained encoder: nothing can be downloaded.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from training.common import from_preset


@dataclass(frozen=True)
class SegNetConfig:
    n_classes: int = 58
    input_size: int = 96
    widths: tuple[int, int, int] = (24, 48, 96)

    def __post_init__(self) -> None:
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))

    @classmethod
    def preset(cls, name: str, **overrides) -> SegNetConfig:
        presets = {
            "smoke": {"input_size": 32, "widths": (8, 16, 16)},
            "cpu": {"input_size": 96, "widths": (24, 48, 96)},
            "gpu": {"input_size": 256, "widths": (64, 128, 256)},
        }
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SegNetConfig:
        return cls(**data)


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1),
        nn.InstanceNorm2d(c_out, affine=True),
        nn.LeakyReLU(0.2),
        nn.Conv2d(c_out, c_out, 3, padding=1),
        nn.InstanceNorm2d(c_out, affine=True),
        nn.LeakyReLU(0.2),
    )


class SegNet(nn.Module):
    """(B, 3, S, S) normalised photo -> (B, n_classes, S, S) logits."""

    def __init__(self, config: SegNetConfig) -> None:
        super().__init__()
        self.config = config
        w1, w2, w3 = config.widths
        self.enc1, self.enc2, self.enc3 = _block(3, w1), _block(w1, w2), _block(w2, w3)
        self.pool = nn.MaxPool2d(2)
        self.up3 = nn.ConvTranspose2d(w3, w2, 2, stride=2)
        self.dec2 = _block(2 * w2, w2)
        self.up2 = nn.ConvTranspose2d(w2, w1, 2, stride=2)
        self.dec1 = _block(2 * w1, w1)
        self.head = nn.Conv2d(w1, config.n_classes, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(image)
        e2 = self.enc2(self.pool(e1))
        e3 = self.enc3(self.pool(e2))
        d2 = self.dec2(torch.cat([self.up3(e3), e2], 1))
        d1 = self.dec1(torch.cat([self.up2(d2), e1], 1))
        return self.head(d1)
