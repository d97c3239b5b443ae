"""GeoNet, stage 2: sharpen each instance's boundary from its probability map and the
image's edge and contour maps, through deformable convolutions.

The paper feeds each Mask R-CNN instance's probability map, with the image's edge and
contour maps, to a deformable-convolution network; the refinement lifts its mean IoU from
75.6 to 87.8. Here, per instance:

- the box around the coarse mask is cut at the working resolution (the photo, at most
  :data:`recognition.segment.MAX_MASK_SIDE` pixels long), never resized;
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

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .train import Job
from .weights import PlainConfig

__all__ = ["FORMAT", "DeformConv2d", "RefineConfig", "RefineJob", "RefineNet", "crop_box", "degrade", "image_maps", "refine_mask"]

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

    def __init__(self, cin: int, cout: int, dilation: int = 1):
        super().__init__()
        self.k = 9
        self.offset = nn.Conv2d(cin, 2 * self.k, 3, padding=1)
        nn.init.zeros_(self.offset.weight)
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
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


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
        nn.init.zeros_(self.dec[-1].weight)
        nn.init.zeros_(self.dec[-1].bias)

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
    return slice(max(0, ys.min() - margin), min(h, ys.max() + 1 + margin)), slice(max(0, xs.min() - margin), min(w, xs.max() + 1 + margin))


def stack_inputs(cfg: RefineConfig, prob: np.ndarray, maps: dict[str, np.ndarray], box: tuple[slice, slice]) -> np.ndarray:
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


# --- training -------------------------------------------------------------------------


def degrade(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A coarse probability map that looks like stage 1's output for the true ``mask``."""
    import cv2

    h, w = mask.shape
    f = rng.uniform(2, 4)
    small = cv2.resize(mask.astype(np.float32), (max(4, int(w / f)), max(4, int(h / f))), interpolation=cv2.INTER_AREA)
    k = int(rng.integers(-1, 2))
    if k:
        op = cv2.dilate if k > 0 else cv2.erode
        small = op(small, np.ones((2, 2), np.uint8))
    # A smooth random warp, a couple of pixels at most.
    gh, gw = small.shape
    flow = rng.normal(0, 0.6, (2, 4, 4)).astype(np.float32)
    fx = cv2.resize(flow[0], (gw, gh), interpolation=cv2.INTER_CUBIC)
    fy = cv2.resize(flow[1], (gw, gh), interpolation=cv2.INTER_CUBIC)
    gx, gy = np.meshgrid(np.arange(gw, dtype=np.float32), np.arange(gh, dtype=np.float32))
    small = cv2.remap(small, gx + fx, gy + fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    prob = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    prob = cv2.GaussianBlur(prob, (0, 0), rng.uniform(0.5, 1.5))
    # Stage 1 is sure inside and outside, unsure near the boundary.
    sharp = rng.uniform(3, 8)
    return (1 / (1 + np.exp(-sharp * (prob - 0.5) * 2))).astype(np.float32)


class _RefineData:
    """One (inputs, target) pair per true instance of a cache, with a fresh degradation."""

    def __init__(self, cache: dict, cfg: RefineConfig, seed: int):
        self.cache, self.cfg, self.seed, self.epoch = cache, cfg, seed, 0
        inst = []
        for i in range(len(cache["image"])):
            for layer, key in enumerate(("body", "profile")):
                for k in range(int((cache["classes"][i][layer] > 0).sum())):
                    inst.append((i, key, k + 1))
        self.items = inst

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, n: int):
        import cv2

        rng = np.random.default_rng((self.seed, self.epoch, n))
        i, key, k = self.items[n]
        mask = np.asarray(self.cache[key][i]) == k
        image = np.asarray(self.cache["image"][i])
        if rng.random() < 0.5:
            mask, image = mask[:, ::-1].copy(), image[:, ::-1].copy()
        prob = degrade(mask, rng)
        # A patch centred near a random point of the true boundary.
        edge = mask ^ cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        ys, xs = np.nonzero(edge)
        p = self.cfg.patch
        h, w = mask.shape
        j = int(rng.integers(len(xs))) if len(xs) else 0
        cy, cx = (ys[j], xs[j]) if len(xs) else (h // 2, w // 2)
        y0 = int(np.clip(cy - p // 2 + rng.integers(-p // 4, p // 4 + 1), 0, h - p))
        x0 = int(np.clip(cx - p // 2 + rng.integers(-p // 4, p // 4 + 1), 0, w - p))
        box = (slice(y0, y0 + p), slice(x0, x0 + p))
        x = stack_inputs(self.cfg, prob, image_maps(image), box)
        y = mask[box].astype(np.float32)[None]
        return torch.from_numpy(x), torch.from_numpy(y)


class RefineJob(Job):
    """Training job for :class:`RefineNet` (driven by :func:`recognition.train.train`)."""

    FORMAT = FORMAT

    def __init__(self, cfg):
        self.cfg = cfg
        self.net_cfg = RefineConfig.from_dict(cfg.net)
        train, val = self._caches()
        self.data = _RefineData(train, self.net_cfg, cfg.seed)
        self.val = _RefineData(val, self.net_cfg, cfg.seed + 1)
        self.net = RefineNet(self.net_cfg)
        self.optimizer = self._optimizer()

    def step(self, batch) -> dict[str, float]:
        x, y = batch
        self.net.train()
        logit = self.net(x)
        p = torch.sigmoid(logit)
        dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
        loss = F.binary_cross_entropy_with_logits(logit, y) + dice
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"loss": float(loss.detach())}

    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        """Mean IoU of the coarse input and of the refined output over whole validation
        instances (the inference path, not training patches)."""
        self.net.eval()
        n = min(self.cfg.eval_images, len(self.val))
        coarse, refined = [], []
        step = max(1, len(self.val) // n)
        for q in range(0, step * n, step):
            i, key, k = self.val.items[q]
            mask = np.asarray(self.val.cache[key][i]) == k
            rng = np.random.default_rng((self.val.seed, q))
            prob = degrade(mask, rng)
            out = refine_mask(self.net, prob, image_maps(np.asarray(self.val.cache["image"][i])))
            for got, acc in ((prob, coarse), (out, refined)):
                u = ((got >= 0.5) | mask).sum()
                acc.append(((got >= 0.5) & mask).sum() / u if u else 1.0)
        return {"iou_coarse": round(float(np.mean(coarse)), 4), "iou_refined": round(float(np.mean(refined)), 4)}
