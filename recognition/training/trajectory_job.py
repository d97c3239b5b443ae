"""Training job for the straight/curved LeNet (:mod:`recognition.vision.trajectory_class`)."""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from recognition.training.job import Job
from recognition.vision.trajectory_class import FORMAT, SIZE, LeNet, LeNetConfig, crop_body

__all__ = ["TrajectoryJob"]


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
    """Training job for the LeNet (driven by :func:`recognition.training.loop.train`)."""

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
