"""The material prediction network (paper section 4.2, supplement table "Material prediction network").

A ResNet backbone reads a colour image with the selected part's mask as a fourth channel, a fully
connected layer embeds the pooled features into a 128-D perception-aware space, and two MLP heads
(FC-512, FC-512, FC-n in the paper) predict the material category and the material label.

The paper starts from ImageNet ResNet-34 weights; nothing can be downloaded here, so every preset
trains from scratch, and the four-channel stem would need adapting anyway. This module is pure: no
data, no losses, no training loop.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
from torch import nn

from training.common import from_preset


@dataclass(frozen=True)
class MaterialNetConfig:
    """Everything needed to rebuild a :class:`MaterialNet`; stored in every checkpoint."""

    input_size: int = 128
    in_channels: int = 4  # RGB + part mask
    widths: tuple[int, ...] = (32, 64, 128, 256)
    blocks: tuple[int, ...] = (2, 2, 2, 2)  # ResNet-18 layout; the paper's ResNet-34 is (3, 4, 6, 3)
    embed_dim: int = 128
    head_hidden: int = 256  # the paper's heads are FC-512, FC-512, FC-n
    head_layers: int = 2  # hidden layers per head
    n_categories: int = 5
    n_materials: int = 600

    def __post_init__(self) -> None:
        if len(self.widths) != len(self.blocks) or not self.widths:
            raise ValueError(
                f"widths {self.widths} and blocks {self.blocks} must have the same, non-zero length"
            )
        # Lists arrive from JSON; keep the dataclass hashable and comparable.
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))
        object.__setattr__(self, "blocks", tuple(int(b) for b in self.blocks))

    @classmethod
    def preset(cls, name: str, **overrides) -> MaterialNetConfig:
        """``smoke`` (tests, seconds), ``cpu`` (ResNet-18-like at 128 px), ``gpu``/``paper`` (ResNet-34 at 224)."""
        presets = {
            "smoke": {"input_size": 64, "widths": (8, 16, 32, 64), "blocks": (1, 1, 1, 1), "head_hidden": 64},
            "cpu": {},
            "gpu": {
                "input_size": 224,
                "widths": (64, 128, 256, 512),
                "blocks": (3, 4, 6, 3),
                "head_hidden": 512,
            },
        }
        presets["paper"] = presets["gpu"]
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["widths"], d["blocks"] = list(self.widths), list(self.blocks)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> MaterialNetConfig:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


class BasicBlock(nn.Module):
    """The ResNet-18/34 residual block: two 3x3 convolutions, a projection shortcut when the shape changes."""

    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.relu = nn.ReLU(inplace=True)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.relu(y + self.shortcut(x))


def _mlp_head(c_in: int, hidden: int, layers: int, c_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for _ in range(layers):
        mods += [nn.Linear(c_in, hidden), nn.ReLU(inplace=True)]
        c_in = hidden
    mods.append(nn.Linear(c_in, c_out))
    return nn.Sequential(*mods)


class MaterialNet(nn.Module):
    """(B, 4, H, W) normalised RGB + mask -> category logits (B, 5), material logits (B, 600), embedding (B, 128)."""

    def __init__(self, config: MaterialNetConfig) -> None:
        super().__init__()
        self.config = config
        w0 = config.widths[0]
        self.stem = nn.Sequential(
            nn.Conv2d(config.in_channels, w0, 7, 2, 3, bias=False),
            nn.BatchNorm2d(w0),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        stages, c_in = [], w0
        for i, (width, n_blocks) in enumerate(zip(config.widths, config.blocks)):
            stride = 1 if i == 0 else 2
            blocks = [BasicBlock(c_in, width, stride)] + [
                BasicBlock(width, width, 1) for _ in range(n_blocks - 1)
            ]
            stages.append(nn.Sequential(*blocks))
            c_in = width
        self.stages = nn.Sequential(*stages)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.embed = nn.Linear(c_in, config.embed_dim)  # the paper's "feature mapping" FC
        self.category_head = _mlp_head(
            config.embed_dim, config.head_hidden, config.head_layers, config.n_categories
        )
        self.material_head = _mlp_head(
            config.embed_dim, config.head_hidden, config.head_layers, config.n_materials
        )
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        # Zero-init the last BN of each block: every residual branch starts as identity (helps from scratch).
        for m in self.modules():
            if isinstance(m, BasicBlock):
                nn.init.zeros_(m.bn2.weight)

    def backbone_parameters(self) -> list[nn.Parameter]:
        """Stem, stages and the embedding FC: what metric learning trains."""
        return [*self.stem.parameters(), *self.stages.parameters(), *self.embed.parameters()]

    def head_parameters(self) -> list[nn.Parameter]:
        return [*self.category_head.parameters(), *self.material_head.parameters()]

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, H, W) -> (B, embed_dim) embedding."""
        x = self.stages(self.stem(x))
        x = self.pool(x).flatten(1)  # (B, widths[-1])
        return self.embed(x)

    def forward_head(self, embedding: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, embed_dim) -> category logits (B, n_categories), material logits (B, n_materials)."""
        return self.category_head(embedding), self.material_head(embedding)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        embedding = self.forward_features(x)
        category_logits, material_logits = self.forward_head(embedding)
        return category_logits, material_logits, embedding


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
