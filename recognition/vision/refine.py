"""GeoNet, stage 2: sharpen each instance's boundary from its probability map and the
image's edge and contour maps, through deformable convolutions.

The paper feeds each Mask R-CNN instance's probability map, with the image's edge and
contour maps, to a deformable-convolution network; the refinement lifts its mean IoU from
75.6 to 87.8. Here, per instance:

- the box around the coarse mask is cut at the working resolution (the photo, at most
  :data:`recognition.vision.segment.MAX_MASK_SIDE` pixels long), never resized;
- input channels (``RefineConfig.inputs``): ``prob`` the coarse probability, ``edge``
  the image's Canny edges (thin, every texture edge too), ``contour`` the gradient
  magnitude at a coarser scale (object outlines, little texture);
- the network predicts a correction to the coarse logit, so an untrained network
  returns its input.

Deformable convolution (Dai et al. 2017) is written with ``grid_sample``: a 3x3 kernel
whose nine taps are moved by offsets predicted per pixel; torchvision's ``deform_conv2d``
computes the same thing but does not install beside this torch.

Training crops come from the synthetic cache: the true mask, degraded the way stage 1
degrades it (a coarser grid, a blur, a slightly wrong width, a little warp), is the
input; the true mask is the target.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from recognition.vision.weights import PlainConfig

__all__ = [
    "FORMAT",
    "DeformConv2d",
    "RefineConfig",
    "RefineNet",
    "crop_box",
    "image_maps",
    "refine_mask",
    "stack_inputs",
]

FORMAT = "autosweep.refine/1"
INPUTS = ("prob", "edge", "contour")


@dataclass(frozen=True)
class RefineConfig(PlainConfig):
    #: Side of the square training patches, cut at the image's own resolution around the
    #: instance's boundary. The network is fully convolutional: at inference it runs on the
    #: instance's whole box, at the same resolution, so no scale changes between the two.
    patch: int = 48
    inputs: tuple[str, ...] = INPUTS
    width: int = 16
    deformable: bool = True

    def __post_init__(self) -> None:
        if "prob" not in self.inputs or set(self.inputs) - set(INPUTS):
            raise ValueError(f"refine inputs must include 'prob' and come from {INPUTS} (got {self.inputs})")
        if self.patch % 4:
            raise ValueError(f"refine patch must be a multiple of 4 (got {self.patch})")


class DeformConv2d(nn.Module):
    """3x3 deformable convolution: taps displaced by learned per-pixel offsets."""

    base: torch.Tensor  # a buffer, registered in __init__

    def __init__(self, cin: int, cout: int, dilation: int = 1):
        super().__init__()
        self.k = 9
        self.offset = nn.Conv2d(cin, 2 * self.k, 3, padding=1)
        nn.init.zeros_(self.offset.weight)
        assert self.offset.bias is not None  # Conv2d's default bias=True
        nn.init.zeros_(self.offset.bias)
        self.weight = nn.Conv2d(cin * self.k, cout, 1, bias=False)
        d = torch.arange(-1, 2, dtype=torch.float32) * dilation
        dy, dx = torch.meshgrid(d, d, indexing="ij")
        self.register_buffer("base", torch.stack([dx.flatten(), dy.flatten()], -1))  # (9, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        off = self.offset(x).view(b, self.k, 2, h, w).permute(0, 1, 3, 4, 2)  # (b, 9, h, w, 2)
        ys, xs = torch.meshgrid(torch.arange(h, dtype=x.dtype), torch.arange(w, dtype=x.dtype), indexing="ij")
        pos = torch.stack([xs, ys], -1)[None, None] + self.base[None, :, None, None] + off
        grid = torch.stack([2 * pos[..., 0] / max(w - 1, 1) - 1, 2 * pos[..., 1] / max(h - 1, 1) - 1], -1)
        taps = F.grid_sample(x, grid.reshape(b, self.k * h, w, 2), align_corners=True, padding_mode="zeros")
        return self.weight(taps.view(b, c, self.k, h, w).reshape(b, c * self.k, h, w))


def _cbr(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, dilation, dilation, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


class RefineNet(nn.Module):
    """(B, len(inputs), S, S) maps -> (B, 1, S, S) refined logit."""

    def __init__(self, cfg: RefineConfig = RefineConfig()):
        super().__init__()
        self.cfg = cfg
        w = cfg.width

        def deform(c):
            conv = DeformConv2d(c, c) if cfg.deformable else nn.Conv2d(c, c, 3, padding=1, bias=False)
            return nn.Sequential(conv, nn.BatchNorm2d(c), nn.ReLU(inplace=True))

        self.enc1 = nn.Sequential(_cbr(len(cfg.inputs), w), _cbr(w, w), deform(w))
        self.enc2 = nn.Sequential(_cbr(w, 2 * w, stride=2), deform(2 * w), _cbr(2 * w, 2 * w, dilation=2))
        self.dec = nn.Sequential(_cbr(3 * w, w), nn.Conv2d(w, 1, 1))
        last = cast(nn.Conv2d, self.dec[-1])
        nn.init.zeros_(last.weight)
        assert last.bias is not None  # Conv2d's default bias=True
        nn.init.zeros_(last.bias)

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        prob = maps[:, :1].clamp(1e-4, 1 - 1e-4)
        a = self.enc1(maps)
        b = F.interpolate(self.enc2(a), size=a.shape[-2:], mode="bilinear", align_corners=False)
        return torch.logit(prob) + self.dec(torch.cat([a, b], 1))


def image_maps(rgb: np.ndarray) -> dict[str, np.ndarray]:
    """Edge and contour maps (H, W) float32 in [0, 1] of a photo (H, W, 3) uint8."""
    import cv2

    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    edge = cv2.Canny(cv2.GaussianBlur(gray, (0, 0), 1.0), 40, 100).astype(np.float32) / 255
    smooth = cv2.GaussianBlur(gray.astype(np.float32) / 255, (0, 0), 2.0)
    mag = np.hypot(cv2.Sobel(smooth, cv2.CV_32F, 1, 0), cv2.Sobel(smooth, cv2.CV_32F, 0, 1))
    contour = np.clip(mag / max(float(np.percentile(mag, 99)), 1e-3), 0, 1)
    return {"edge": edge, "contour": contour}


def crop_box(mask: np.ndarray, margin: int = 6) -> tuple[slice, slice] | None:
    """The mask's bounding box grown by ``margin`` pixels, clipped to the image."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return None
    h, w = mask.shape
    return slice(max(0, ys.min() - margin), min(h, ys.max() + 1 + margin)), slice(
        max(0, xs.min() - margin), min(w, xs.max() + 1 + margin)
    )


def stack_inputs(
    cfg: RefineConfig, prob: np.ndarray, maps: dict[str, np.ndarray], box: tuple[slice, slice]
) -> np.ndarray:
    """(len(inputs), h, w) float32: the input channels cut to ``box``."""
    chans = {"prob": prob, **maps}
    return np.stack([chans[k][box] for k in cfg.inputs]).astype(np.float32)


@torch.no_grad()
def refine_mask(net: RefineNet, prob: np.ndarray, maps: dict[str, np.ndarray]) -> np.ndarray:
    """Refined probability (H, W) of one instance from its coarse probability (H, W),
    both at the resolution of ``maps`` (see :func:`image_maps`)."""
    # The box holds every pixel stage 1 was unsure of, and a margin for the correction.
    box = crop_box(prob >= 0.02)
    if box is None:
        return prob
    x = torch.from_numpy(stack_inputs(net.cfg, prob, maps, box))[None]
    h, w = x.shape[-2:]
    # Even sides for the stride-2 branch.
    x = F.pad(x, (0, w % 2, 0, h % 2), mode="replicate")
    out = prob.copy()
    out[box] = torch.sigmoid(net(x))[0, 0, :h, :w].numpy()
    return out
