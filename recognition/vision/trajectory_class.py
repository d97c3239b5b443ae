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

from recognition.vision.weights import PlainConfig

__all__ = ["FORMAT", "LeNet", "LeNetConfig", "TrajectoryClassifier", "crop_body"]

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
        self.classify = nn.Sequential(
            nn.Flatten(), nn.Linear(cin * side * side, cfg.hidden), nn.ReLU(inplace=True), nn.Linear(cfg.hidden, 1)
        )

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
    out = [
        cv2.warpAffine(c.astype(np.float32), m, (SIZE, SIZE), flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
        for c in chans
    ]
    return np.stack(out).astype(np.float32)


class TrajectoryClassifier:
    """The shipped (or a given) LeNet, ready to call on masks."""

    def __init__(self, path: Path | None = None):
        from recognition.vision.weights import load_checkpoint, shipped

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
