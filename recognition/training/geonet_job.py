"""Training job for GeoNet stage 1 (driven by :func:`recognition.training.loop.train`).

Losses, per layer (body, profile):
- class: cross-entropy plus soft Dice of the two part classes (profiles are small; Dice
  keeps them from drowning in background pixels);
- centre: CenterNet's penalty-reduced focal loss on the heat map;
- offset: L1 on the pixels of instances, in units of ``OFFSET_SCALE`` pixels.
"""

from __future__ import annotations

from typing import cast

import numpy as np
import torch
from torch.nn import functional as F

from recognition.masks import MaskClass
from recognition.metrics import MaskScores
from recognition.training.dataset import SegmentationData
from recognition.training.job import Job, TrainConfig
from recognition.vision.geonet import FORMAT, OFFSET_SCALE, GeoNet, GeoNetConfig
from recognition.vision.instances import LAYERS, MASK_CLASS, heads_to_instances

__all__ = ["GeoNetJob", "geonet_loss"]


def _dice(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    prob = torch.softmax(logits, 1)[:, 1:]
    onehot = F.one_hot(target, 3).permute(0, 3, 1, 2)[:, 1:].float()
    inter = (prob * onehot).sum((0, 2, 3))
    denom = prob.sum((0, 2, 3)) + onehot.sum((0, 2, 3))
    return (1 - (2 * inter + 1) / (denom + 1)).mean()


def _focal(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
    pos = target > 0.99
    neg_w = (1 - target) ** 4
    loss = -(pos * (1 - p) ** 2 * torch.log(p) + (~pos) * neg_w * p**2 * torch.log(1 - p))
    return loss.sum() / pos.sum().clamp(min=1)


def geonet_loss(
    out: dict[str, torch.Tensor],
    batch: dict[str, torch.Tensor],
    *,
    center_weight: float = 1.0,
    cuboid_weight: float = 1.0,
) -> dict[str, torch.Tensor]:
    """The loss terms and their sum. ``cuboid_weight`` weighs the cuboid class in the
    cross-entropy (cuboids are the minority, and look like cylinders until their flat
    faces are learned); ``center_weight`` weighs the heat-map terms."""
    terms = {}
    weight = torch.tensor([1.0, 1.0, cuboid_weight], device=batch[LAYERS[0]].device)
    for i, name in enumerate(LAYERS):
        target = batch[name]
        terms[f"loss_{name}"] = F.cross_entropy(out[name], target, weight=weight) + _dice(out[name], target)
        terms[f"loss_{name}_center"] = center_weight * _focal(out["center"][:, i], batch[f"{name}_heat"])
        inside = (batch[f"{name}_inst"] > 0).unsqueeze(1).float()
        err = (out["offset"][:, 2 * i : 2 * i + 2] - batch[f"{name}_offset"] / OFFSET_SCALE).abs() * inside
        terms[f"loss_{name}_offset"] = err.sum() / inside.sum().clamp(min=1) / 2
    terms["loss"] = cast(torch.Tensor, sum(terms.values()))  # a Tensor: terms is never empty
    return terms


def _true_instances(body: np.ndarray, prof: np.ndarray, classes: np.ndarray) -> list[tuple[MaskClass, np.ndarray]]:
    out = []
    for layer, inst in enumerate((body, prof)):
        for k in np.unique(inst):
            if k:
                out.append((MASK_CLASS[layer, int(classes[layer][k - 1])], inst == k))
    return out


class GeoNetJob(Job):
    FORMAT = FORMAT

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net_cfg = GeoNetConfig.from_dict(cfg.net)
        self.train_cache, self.val_cache = self._caches()
        self.net = GeoNet(self.net_cfg)
        self.optimizer = self._optimizer()
        self.data = SegmentationData(self.train_cache, crop=cfg.crop, sigma=self.net_cfg.center_sigma, seed=cfg.seed)

    def step(self, batch: dict) -> dict[str, float]:
        self.net.train()
        out = self.net(batch["image"])
        terms = geonet_loss(out, batch, center_weight=self.cfg.center_weight, cuboid_weight=self.cfg.cuboid_weight)
        self.optimizer.zero_grad(set_to_none=True)
        terms["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), 5.0)
        self.optimizer.step()
        return {k: float(v.detach()) for k, v in terms.items()}

    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        self.net.eval()
        c = self.val_cache
        n = min(self.cfg.eval_images, len(c["image"]))
        scores = MaskScores(thresholds=(0.5, 0.7))
        for i in range(0, n, 8):
            idx = range(i, min(n, i + 8))
            x = torch.from_numpy(np.stack([np.asarray(c["image"][j]) for j in idx]).astype(np.float32) / 255).permute(
                0, 3, 1, 2
            )
            out = {k: v.cpu() for k, v in self.net(x.to(self.device)).items()}
            for b, j in enumerate(idx):
                pred = [(cls, m, s) for cls, m, s, _ in heads_to_instances(out, b)]
                scores.add(
                    _true_instances(np.asarray(c["body"][j]), np.asarray(c["profile"][j]), np.asarray(c["classes"][j])),
                    pred,
                )
        s = scores.summary()
        return {k: round(float(v), 4) for k, v in s.items()}
