"""Straight or curved trajectory? The paper's LeNet on a 56x56 crop of a body and its profiles.

Input: two channels, the body mask and the profile pixels inside it, cropped square around
the body and resized to 56x56. Output: the probability that the body's axis is curved.
The modeling stage fits only the predicted kind when the network is sure, and both
(keeping the one whose silhouette matches better) when it is not.

This is the network as torch trains it. Inference runs the same weights in numpy
(:mod:`recognition.vision.trajectory_infer`, re-exported here: ``TrajectoryClassifier``,
``crop_body``, the config), so a run on given masks never imports torch.
"""

from __future__ import annotations

import torch
from torch import nn

from recognition.vision.trajectory_infer import FORMAT, KERNEL, SIZE, LeNetConfig, TrajectoryClassifier, crop_body

__all__ = ["FORMAT", "SIZE", "LeNet", "LeNetConfig", "TrajectoryClassifier", "crop_body"]


class LeNet(nn.Module):
    """(B, 2, 56, 56) -> (B,) logit of 'curved'."""

    def __init__(self, cfg: LeNetConfig = LeNetConfig()):
        super().__init__()
        self.cfg = cfg
        layers, cin = [], 2
        for c in cfg.channels:
            layers += [nn.Conv2d(cin, c, KERNEL, padding=KERNEL // 2), nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            cin = c
        self.features = nn.Sequential(*layers)
        side = SIZE // 2 ** len(cfg.channels)
        self.classify = nn.Sequential(
            nn.Flatten(), nn.Linear(cin * side * side, cfg.hidden), nn.ReLU(inplace=True), nn.Linear(cfg.hidden, 1)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classify(self.features(x))[:, 0]
