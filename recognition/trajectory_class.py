"""Straight or curved trajectory? The paper's LeNet on a 56x56 crop of a body and its profiles.

Input: two channels, the body mask and the profile pixels inside it, cropped square around
the body and resized to 56x56. Output: the probability that the body's axis is curved.
The modeling stage fits only the predicted kind when the network is sure, and both
(keeping the one whose silhouette matches better) when it is not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .train import Job
from .weights import PlainConfig

__all__ = ["FORMAT", "LeNet", "LeNetConfig", "TrajectoryClassifier", "TrajectoryJob", "crop_body"]

FORMAT = "autosweep.trajectory/1"
SIZE = 56


@dataclass(frozen=True)
class LeNetConfig(PlainConfig):
    channels: tuple[int, ...] = (8, 16, 32)
    hidden: int = 64


class LeNet(nn.Module):
    """(B, 2, 56, 56) -> (B,) logit of 'curved'."""

    def __init__(self, cfg: LeNetConfig = LeNetConfig()):
        super().__init__()
        self.cfg = cfg
        layers, cin = [], 2
        for c in cfg.channels:
            layers += [nn.Conv2d(cin, c, 5, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            cin = c
        self.features = nn.Sequential(*layers)
        side = SIZE // 2 ** len(cfg.channels)
        self.classify = nn.Sequential(nn.Flatten(), nn.Linear(cin * side * side, cfg.hidden), nn.ReLU(inplace=True), nn.Linear(cfg.hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classify(self.features(x))[:, 0]


def crop_body(body: np.ndarray, profiles: np.ndarray) -> np.ndarray | None:
    """(2, 56, 56) float32 input for one body mask (H, W) and the profile mask (H, W)."""
    import cv2

    ys, xs = np.nonzero(body)
    if len(xs) < 4:
        return None
    cx, cy = (xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2
    side = max(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1) * 1.1 + 2
    s = SIZE / side
    m = np.array([[s, 0, SIZE / 2 - s * cx], [0, s, SIZE / 2 - s * cy]], np.float32)
    chans = [body, profiles & body]
    out = [cv2.warpAffine(c.astype(np.float32), m, (SIZE, SIZE), flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR) for c in chans]
    return np.stack(out).astype(np.float32)


class TrajectoryClassifier:
    """The shipped (or a given) LeNet, ready to call on masks."""

    def __init__(self, path: Path | None = None):
        from .weights import load_checkpoint, shipped

        data = load_checkpoint(path or shipped("trajectory.pt"), FORMAT)
        self.net = LeNet(LeNetConfig.from_dict(data["config"]))
        self.net.load_state_dict(data["state_dict"])
        self.net.eval()

    @torch.no_grad()
    def p_curved(self, body: np.ndarray, profiles: np.ndarray) -> float:
        x = crop_body(body, profiles)
        if x is None:
            return 0.5
        return float(torch.sigmoid(self.net(torch.from_numpy(x)[None]))[0])


# --- training -------------------------------------------------------------------------


class _Bodies:
    def __init__(self, cache: dict, seed: int, augment: bool):
        self.cache, self.seed, self.augment, self.epoch = cache, seed, augment, 0
        self.items = [(i, k) for i in range(len(cache["image"])) for k in range(32) if cache["curved"][i][k] >= 0]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, n: int):
        import cv2

        i, k = self.items[n]
        body = np.asarray(self.cache["body"][i]) == k + 1
        prof = np.asarray(self.cache["profile"][i]) > 0
        if self.augment:
            rng = np.random.default_rng((self.seed, self.epoch, n))
            # Straightness survives flips, quarter turns and a pixel of erosion or dilation.
            t = int(rng.integers(0, 8))
            body, prof = np.rot90(body, t % 4), np.rot90(prof, t % 4)
            if t >= 4:
                body, prof = body[:, ::-1], prof[:, ::-1]
            if rng.random() < 0.3:
                op = cv2.dilate if rng.random() < 0.5 else cv2.erode
                body = op(body.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        x = crop_body(np.ascontiguousarray(body), np.ascontiguousarray(prof))
        if x is None:
            x = np.zeros((2, SIZE, SIZE), np.float32)
        return torch.from_numpy(x), torch.tensor(float(self.cache["curved"][i][k]))


class TrajectoryJob(Job):
    """Training job for the LeNet (driven by :func:`recognition.train.train`)."""

    FORMAT = FORMAT

    def __init__(self, cfg):
        self.cfg = cfg
        self.net_cfg = LeNetConfig.from_dict(cfg.net)
        train, val = self._caches()
        self.data = _Bodies(train, cfg.seed, True)
        self.val = _Bodies(val, cfg.seed, False)
        self.net = LeNet(self.net_cfg)
        self.optimizer = self._optimizer()
        labels = np.array([self.data.cache["curved"][i][k] for i, k in self.data.items], np.float32)
        # Curved bodies are the minority; weigh them up to balance the loss.
        self.pos_weight = torch.tensor(float((1 - labels.mean()) / max(labels.mean(), 1e-3)))

    def step(self, batch) -> dict[str, float]:
        x, y = batch
        self.net.train()
        loss = F.binary_cross_entropy_with_logits(self.net(x), y, pos_weight=self.pos_weight)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"loss": float(loss.detach())}

    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        self.net.eval()
        right, n, curved_right, curved = 0, 0, 0, 0
        for j in range(0, len(self.val), 256):
            xs, ys = zip(*(self.val[q] for q in range(j, min(len(self.val), j + 256))), strict=True)
            pred = self.net(torch.stack(xs)) > 0
            y = torch.stack(ys) > 0.5
            right += int((pred == y).sum())
            n += len(y)
            curved_right += int((pred & y).sum())
            curved += int(y.sum())
        return {"accuracy": round(right / max(n, 1), 4), "curved_recall": round(curved_right / max(curved, 1), 4)}
