"""The image translation network (paper section 4.1, supplement table "Image translation network").

CoCosNet-style (Zhang et al. 2020), one network per category:

* two **domain adaptors**: F_s reads the one-hot semantic projection O_s (B, L+1, H, W), F_c the
  exemplar photo P_c (B, 3, H, W); each downsamples twice (H/4) and a block shared by both (the
  paper's "adaptive feature block") maps them into one feature space (B, C, H/4, W/4);
* a **correspondence layer**: features centred (minus the per-image channel mean over positions) and
  L2-normalised per position; the cosine correlation M = f_s^T f_c (B, hw, hw); a softmax at low
  temperature over the exemplar's positions warps P_c (downsampled to h, w) into O_s's layout ->
  ``warped_color`` r; the softmax of M^T over the projection's positions warps O_s's one-hot into P_c's
  layout -> P̂_s, upsampled bilinearly to (H, W) -> ``translated_segmentation`` (soft; argmax = labels);
* a **generator**: a small U-Net conditioned on O_s (its one-hot at full resolution) and the warped
  colour, predicting a residual on the upsampled r -> ``translated_color`` Ô_c (B, 3, H, W).

Why 1/4 resolution: the correlation matrix is (hw)² per image. At 128 px input 32x32 features give a
1024² matrix (about 2 ms in onnxruntime, STACK-NOTES), at 256 px 64x64 features give 4096² (64 MiB,
26-39 ms): the paper's size is affordable on a GPU, while 1/2 resolution (128² features, 16384², 1 GiB
per image) is not affordable anywhere. 1/8 would lose thin parts (legs, slats are 2-4 px at 32x32).

Departures from the paper, and why: no VGG-initialised anything (nothing can be downloaded);
instance norm + leaky ReLU as CoCosNet, but much narrower than the table's 64-512 channels on the
cpu preset; a U-Net generator instead of CoCosNet's SPADE decoder with non-local block (the U-Net is
several times cheaper on a CPU, and the warped colour enters it as input rather than via per-layer
modulation). This module is pure: no data, no losses, no training loop.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

from training.common import from_preset

FEATURE_STRIDE = 4  # the adaptors downsample twice


@dataclass(frozen=True)
class TranslationNetConfig:
    """Everything needed to rebuild a :class:`TranslationNet`; stored in every checkpoint."""

    n_classes: int = 58  # label vocabulary + background (chair: 57 + 1)
    input_size: int = 128
    adaptor_widths: tuple[int, int, int] = (16, 32, 64)  # at H, H/2, H/4 (the paper: 64, 128-256, 512)
    adaptor_blocks: int = 1  # residual blocks per adaptor (at H/4)
    shared_blocks: int = 1  # residual blocks of the shared "adaptive feature block"
    feature_channels: int = 64  # C of the shared feature space
    temperature: float = 0.01  # CoCosNet's softmax temperature on cosine similarities
    generator_widths: tuple[int, int, int] = (16, 32, 64)  # U-Net at H, H/2, H/4
    generator_blocks: int = 1  # residual blocks at the U-Net's bottleneck
    label_embedding: int = 16  # a 1x1 conv embeds the (L+1)-channel one-hot first: a 3x3 conv on 58 channels
    #                            at full resolution was the costliest layer, and one-hot input needs no more

    def __post_init__(self) -> None:
        object.__setattr__(self, "adaptor_widths", tuple(int(w) for w in self.adaptor_widths))
        object.__setattr__(self, "generator_widths", tuple(int(w) for w in self.generator_widths))
        if len(self.adaptor_widths) != 3 or len(self.generator_widths) != 3:
            raise ValueError("adaptor_widths and generator_widths need three entries (H, H/2, H/4)")
        if self.input_size % FEATURE_STRIDE:
            raise ValueError(f"input_size must be a multiple of {FEATURE_STRIDE}")
        if not self.temperature > 0:
            raise ValueError("temperature must be positive")

    @property
    def feature_size(self) -> int:
        return self.input_size // FEATURE_STRIDE

    @classmethod
    def preset(cls, name: str, **overrides) -> TranslationNetConfig:
        """``smoke`` (tests: 64 px, 16x16 features), ``cpu`` (128 px, 32x32), ``gpu``/``paper`` (256 px, 64x64)."""
        presets = {
            "smoke": {
                "input_size": 64,
                "adaptor_widths": (8, 16, 32),
                "adaptor_blocks": 1,
                "shared_blocks": 1,
                "feature_channels": 32,
                "generator_widths": (8, 16, 32),
                "generator_blocks": 1,
                "label_embedding": 8,
            },
            "cpu": {},
            "gpu": {
                "input_size": 256,
                "adaptor_widths": (64, 128, 256),
                "adaptor_blocks": 3,
                "shared_blocks": 2,
                "feature_channels": 256,
                "generator_widths": (64, 128, 256),
                "generator_blocks": 4,
                "label_embedding": 32,
            },
        }
        presets["paper"] = presets["gpu"]
        return from_preset(cls, presets, name, overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["adaptor_widths"], d["generator_widths"] = list(self.adaptor_widths), list(self.generator_widths)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> TranslationNetConfig:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


def _conv(c_in: int, c_out: int, k: int = 3, s: int = 1) -> nn.Sequential:
    """Conv, instance norm, leaky ReLU (CoCosNet's unit); k4s2 halves the resolution."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, s, (k - 1) // 2 if s == 1 else 1),
        nn.InstanceNorm2d(c_out, affine=True),
        nn.LeakyReLU(0.2, inplace=True),
    )


class ResBlock(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c, c, 3, 1, 1),
            nn.InstanceNorm2d(c, affine=True),
            nn.LeakyReLU(0.2, inplace=True),
            nn.Conv2d(c, c, 3, 1, 1),
            nn.InstanceNorm2d(c, affine=True),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class DomainAdaptor(nn.Module):
    """(B, c_in, H, W) -> (B, C, H/4, W/4): the supplement's k3s1, k4s2, k3s1, k4s2, k3s1, resblocks."""

    def __init__(self, c_in: int, widths: tuple[int, int, int], blocks: int, c_out: int) -> None:
        super().__init__()
        w0, w1, w2 = widths
        self.net = nn.Sequential(
            _conv(c_in, w0),
            _conv(w0, w1, 4, 2),
            _conv(w1, w1),
            _conv(w1, w2, 4, 2),
            _conv(w2, c_out),
            *[ResBlock(c_out) for _ in range(blocks)],
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def normalise_features(f: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) -> (B, C, h*w): minus each channel's mean over the image, unit length per position."""
    f = f.flatten(2)  # (B, C, hw)
    f = f - f.mean(dim=2, keepdim=True)
    return f / (f.norm(dim=1, keepdim=True) + 1e-6)


class Correspondence(nn.Module):
    """Cosine correlation and softmax warping in both directions (no weights).

    Given features f_s, f_c (B, C, h, w) returns attention maps
    ``a_sc`` (B, hw_s, hw_c): row i = where projection position i looks in the exemplar, and
    ``a_cs`` (B, hw_c, hw_s): the transpose direction, softmax over the projection's positions.
    """

    def __init__(self, temperature: float) -> None:
        super().__init__()
        self.temperature = temperature

    def forward(self, f_s: torch.Tensor, f_c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s, c = normalise_features(f_s), normalise_features(f_c)  # (B, C, hw)
        corr = torch.bmm(s.transpose(1, 2), c)  # (B, hw_s, hw_c) cosine similarities
        a_sc = F.softmax(corr / self.temperature, dim=2)  # over exemplar positions
        a_cs = F.softmax(corr.transpose(1, 2) / self.temperature, dim=2)  # (B, hw_c, hw_s)
        return a_sc, a_cs


def warp(attention: torch.Tensor, image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Apply attention (B, hw_out, hw_in) to image (B, K, h_in, w_in) -> (B, K, *size)."""
    b, k = image.shape[0], image.shape[1]
    flat = image.flatten(2).transpose(1, 2)  # (B, hw_in, K)
    out = torch.bmm(attention, flat)  # (B, hw_out, K)
    return out.transpose(1, 2).reshape(b, k, size[0], size[1])


class UNetGenerator(nn.Module):
    """(embedded O_s, up(r)) at (H, W) and r at (h, w) -> a colour residual (B, 3, H, W)."""

    def __init__(self, c_labels: int, widths: tuple[int, int, int], blocks: int) -> None:
        super().__init__()
        w0, w1, w2 = widths
        self.enc0 = _conv(c_labels + 3, w0)
        self.enc1 = _conv(w0, w1, 4, 2)
        self.enc2 = _conv(w1, w2, 4, 2)
        self.mid = nn.Sequential(_conv(w2 + 3, w2), *[ResBlock(w2) for _ in range(blocks)])
        self.dec1 = _conv(w2 + w1, w1)
        self.dec0 = _conv(w1 + w0, w0)
        self.out = nn.Conv2d(w0, 3, 3, 1, 1)
        nn.init.zeros_(self.out.weight)  # starts as the identity on the upsampled warp
        nn.init.zeros_(self.out.bias)

    def forward(self, labels: torch.Tensor, warped_up: torch.Tensor, warped: torch.Tensor) -> torch.Tensor:
        e0 = self.enc0(torch.cat([labels, warped_up], 1))  # (B, w0, H, W)
        e1 = self.enc1(e0)  # (B, w1, H/2, W/2)
        e2 = self.enc2(e1)  # (B, w2, H/4, W/4)
        m = self.mid(torch.cat([e2, warped], 1))  # (B, w2, H/4, W/4)
        d1 = self.dec1(
            torch.cat([F.interpolate(m, scale_factor=2.0, mode="nearest"), e1], 1)
        )  # (B, w1, H/2, W/2)
        d0 = self.dec0(
            torch.cat([F.interpolate(d1, scale_factor=2.0, mode="nearest"), e0], 1)
        )  # (B, w0, H, W)
        return self.out(d0)


class TranslationNet(nn.Module):
    """``forward(projection_onehot (B, L+1, H, W), exemplar (B, 3, H, W) in [-1, 1])`` ->
    ``translated_color`` (B, 3, H, W), ``translated_segmentation`` (B, L+1, H, W) soft, ``warped_color`` (B, 3, h, w).
    """

    def __init__(self, config: TranslationNetConfig) -> None:
        super().__init__()
        self.config = config
        c = config.feature_channels
        e = config.label_embedding
        self.embed_s = nn.Conv2d(
            config.n_classes, e, 1
        )  # label embedding for F_s (a lookup table on one-hot)
        self.adapt_s = DomainAdaptor(e, config.adaptor_widths, config.adaptor_blocks, c)
        self.adapt_c = DomainAdaptor(3, config.adaptor_widths, config.adaptor_blocks, c)
        self.shared = nn.Sequential(*[ResBlock(c) for _ in range(config.shared_blocks)], nn.Conv2d(c, c, 1))
        self.correspondence = Correspondence(config.temperature)
        self.generator = UNetGenerator(e, config.generator_widths, config.generator_blocks)
        self.embed_g = nn.Conv2d(config.n_classes, e, 1)  # the generator's own label embedding

    # -- the parts, usable on their own (the losses reuse them) ---------------------------------

    def adapt_projection(self, onehot: torch.Tensor) -> torch.Tensor:
        """F_s: (B, L+1, H, W) -> adapted features (B, C, H/4, W/4), before the shared block (L_domain's input)."""
        return self.adapt_s(self.embed_s(onehot))

    def adapt_exemplar(self, image: torch.Tensor) -> torch.Tensor:
        """F_c: (B, 3, H, W) -> (B, C, H/4, W/4)."""
        return self.adapt_c(image)

    def forward_features(
        self, onehot: torch.Tensor, image: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Shared-space features (f_s, f_c), each (B, C, H/4, W/4)."""
        return self.shared(self.adapt_projection(onehot)), self.shared(self.adapt_exemplar(image))

    def forward_head(
        self, onehot: torch.Tensor, image: torch.Tensor, f_s: torch.Tensor, f_c: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Correspondence, warps and generator from given features; returns every intermediate the losses need."""
        h, w = f_s.shape[2], f_s.shape[3]
        big = (onehot.shape[2], onehot.shape[3])
        a_sc, a_cs = self.correspondence(f_s, f_c)  # (B, hw, hw) each
        image_small = F.avg_pool2d(image, FEATURE_STRIDE)  # (B, 3, h, w)
        onehot_small = F.avg_pool2d(onehot, FEATURE_STRIDE)  # (B, L+1, h, w), soft at part borders
        warped = warp(a_sc, image_small, (h, w))  # (B, 3, h, w): exemplar colour in O_s's layout
        seg_small = warp(a_cs, onehot_small, (h, w))  # (B, L+1, h, w): O_s labels in P_c's layout
        seg = F.interpolate(seg_small, size=big, mode="bilinear", align_corners=False)  # (B, L+1, H, W)
        warped_up = F.interpolate(warped, size=big, mode="bilinear", align_corners=False)  # (B, 3, H, W)
        color = warped_up + self.generator(self.embed_g(onehot), warped_up, warped)  # (B, 3, H, W)
        return {
            "translated_color": color,
            "translated_segmentation": seg,
            "warped_color": warped,
            "a_sc": a_sc,
            "a_cs": a_cs,
        }

    def forward(
        self, onehot: torch.Tensor, image: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        f_s, f_c = self.forward_features(onehot, image)
        out = self.forward_head(onehot, image, f_s, f_c)
        return out["translated_color"], out["translated_segmentation"], out["warped_color"]


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
