"""GeoNet, stage 1: a compact encoder-decoder that segments a photo into part instances.

The paper's GeoNet is Mask R-CNN (two ResNet-101 stacks) followed by a refinement network.
Here the first stage is sized for a 2-core CPU: a residual encoder (strides 2..32) and a
U-Net decoder back to stride 2 or 4, with four heads read there and upsampled:

- ``body``    (3): background / cylinder body / cuboid body. Body masks never overlap
  (a pixel belongs to the part its ray meets first), so one softmax covers them.
- ``profile`` (3): none / cylinder profile / cuboid profile. A profile lies inside its
  body, so it is a second, independent layer.
- ``center``  (2): a heat map of instance centres, one channel per layer.
- ``offset``  (4): for every pixel, the vector (dx, dy) to its instance's centre, per
  layer, in input pixels / :data:`OFFSET_SCALE`.

Instances come from grouping pixels by centre (Panoptic-DeepLab's bottom-up recipe),
which separates touching parts of one class (a lamp's base and shade, a mug's body and
handle) without a detector's boxes; see :mod:`recognition.vision.instances`.

:class:`GeoNetConfig` is read by training and inference alike and is saved with the
weights, so a checkpoint always rebuilds the network that made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import torch
from torch import nn
from torch.nn import functional as F

from recognition.vision.weights import PlainConfig

__all__ = ["FORMAT", "HEADS", "OFFSET_SCALE", "GeoNet", "GeoNetConfig"]

#: The checkpoint format of GeoNet's weights (:mod:`recognition.vision.weights`).
FORMAT = "autosweep.geonet/1"

#: Offsets are regressed in units of this many input pixels (keeps targets near 1).
OFFSET_SCALE = 32.0
#: Output channels per head, in the order they are stacked.
HEADS = {"body": 3, "profile": 3, "center": 2, "offset": 4}


@dataclass(frozen=True)
class GeoNetConfig(PlainConfig):
    """The network's shape and the input it expects."""

    #: The photo is resized so that its longer side is this many pixels (a multiple of 32).
    input_size: int = 256
    #: Channels at strides 2, 4, 8, 16, 32.
    widths: tuple[int, ...] = (24, 32, 48, 64, 96)
    #: Residual blocks per stage after its strided convolution.
    blocks: tuple[int, ...] = (1, 1, 2, 2, 1)
    #: Channels of the decoder's last level, where the heads are read.
    decoder: int = 32
    #: Stride of that level: 2, or 4 (cheaper by half; the refinement restores the detail).
    head_stride: int = 2
    #: Gaussian sigma (input pixels) of the centre heat map targets.
    center_sigma: float = 5.0

    def __post_init__(self) -> None:
        if self.input_size % 32:
            raise ValueError(f"input_size must be a multiple of 32 (got {self.input_size})")
        if self.head_stride not in (2, 4):
            raise ValueError(f"head_stride must be 2 or 4 (got {self.head_stride})")
        if len(self.widths) != 5 or len(self.blocks) != 5:
            raise ValueError("widths and blocks need one entry per stride 2, 4, 8, 16, 32")


def _cbr(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _Residual(nn.Module):
    def __init__(self, c: int, dilation: int = 1):
        super().__init__()
        self.a = _cbr(c, c, dilation=dilation)
        self.b = nn.Sequential(nn.Conv2d(c, c, 3, padding=dilation, dilation=dilation, bias=False), nn.BatchNorm2d(c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.b(self.a(x)), inplace=True)


class _Context(nn.Module):
    """Global average context added back to the deepest features (what an object is
    depends on the whole image: a profile is an ellipse *at the end of* a body)."""

    def __init__(self, c: int):
        super().__init__()
        self.proj = nn.Sequential(nn.Conv2d(c, c, 1), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.proj(F.adaptive_avg_pool2d(x, 1))


class GeoNet(nn.Module):
    """Photo (B, 3, H, W) in [0, 1] -> dict of head logits (B, C, H, W); H, W multiples of 32."""

    mean: torch.Tensor  # buffers, registered in __init__
    std: torch.Tensor

    def __init__(self, cfg: GeoNetConfig = GeoNetConfig()):
        super().__init__()
        self.cfg = cfg
        w, n = cfg.widths, cfg.blocks
        stages, cin = [], 3
        for i, (c, k) in enumerate(zip(w, n, strict=True)):
            # The two deepest stages dilate their blocks: a wider view at little cost.
            layers = [_cbr(cin, c, stride=2)] + [_Residual(c, dilation=1 + (i >= 3)) for _ in range(k)]
            stages.append(nn.Sequential(*layers))
            cin = c
        self.stages = nn.ModuleList(stages)
        self.context = _Context(w[-1])
        # Decoder: upsample, concatenate the skip, convolve; stride 32 -> 2.
        self.up = nn.ModuleList()
        dec = w[-1]
        skips = w[:-1] if cfg.head_stride == 2 else w[1:-1]
        for skip in reversed(skips):
            out = max(cfg.decoder, skip)
            self.up.append(_cbr(dec + skip, out))
            dec = out
        self.head = nn.Sequential(_cbr(dec, cfg.decoder), nn.Conv2d(cfg.decoder, sum(HEADS.values()), 1))
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))
        self._init()

    def _init(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        # Start the centre heat map near zero everywhere (it is mostly zero).
        last = cast(nn.Conv2d, self.head[-1])
        assert last.bias is not None  # Conv2d's default bias=True
        start = HEADS["body"] + HEADS["profile"]
        nn.init.constant_(last.bias[start : start + HEADS["center"]], -4.0)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        x = (image - self.mean) / self.std
        skips = []
        for stage in self.stages:
            x = stage(x)
            skips.append(x)
        x = self.context(skips.pop())
        if self.cfg.head_stride == 4:
            skips = skips[1:]
        for up, skip in zip(self.up, reversed(skips), strict=True):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = up(torch.cat([x, skip], 1))
        x = self.head(x)
        x = F.interpolate(x, scale_factor=self.cfg.head_stride, mode="bilinear", align_corners=False)
        return dict(zip(HEADS, torch.split(x, list(HEADS.values()), 1), strict=True))
