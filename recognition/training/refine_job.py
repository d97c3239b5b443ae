"""Training job for the boundary refinement (:mod:`recognition.vision.refine`).

Training crops come from the synthetic cache: the true mask, degraded the way stage 1
degrades it (a coarser grid, a blur, a slightly wrong width, a little warp), is the
input; the true mask is the target.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from recognition.training.job import Job
from recognition.vision.refine import FORMAT, RefineConfig, RefineNet, image_maps, refine_mask, stack_inputs

__all__ = ["RefineJob", "degrade"]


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
    """Training job for :class:`RefineNet` (driven by :func:`recognition.training.loop.train`)."""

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
        coarse: list[float] = []
        refined: list[float] = []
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
