"""The straight/curved LeNet at inference, in numpy: no torch import.

The network (:class:`recognition.vision.trajectory_class.LeNet`, which training uses) is
three 5x5 convolutions with max pooling and two linear layers on a 56x56 crop: small
enough that a numpy forward pass costs about a millisecond, while importing torch for it
costs seconds. So ``autosweep run --masks`` never imports torch. The weights are the
shipped checkpoint's own bytes (:func:`recognition.vision.weights.load_arrays`); the
forward pass runs in float64 and agrees with torch's float32 one to about 1e-6 in
probability (``tests/vision/test_trajectory_infer.py``), which the modeling stage only
compares with its thresholds (0.2 and 0.8).

Input: two channels, the body mask and the profile pixels inside it, cropped square around
the body and resized to 56x56. Output: the probability that the body's axis is curved.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recognition.vision.weights import PlainConfig

__all__ = ["FORMAT", "SIZE", "LeNetConfig", "TrajectoryClassifier", "crop_body", "lenet_forward"]

FORMAT = "autosweep.trajectory/1"
SIZE = 56
#: The LeNet's convolution kernel (odd: padded to keep the size).
KERNEL = 5


@dataclass(frozen=True)
class LeNetConfig(PlainConfig):
    channels: tuple[int, ...] = (8, 16, 32)
    hidden: int = 64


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


def _conv(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """``Conv2d(padding=KERNEL // 2)``: x (C, H, W), weight (O, C, k, k) -> (O, H, W)."""
    c, h, w = x.shape
    pad = KERNEL // 2
    windows = np.lib.stride_tricks.sliding_window_view(
        np.pad(x, ((0, 0), (pad, pad), (pad, pad))), (KERNEL, KERNEL), axis=(1, 2)
    )  # (C, H, W, k, k)
    cols = windows.transpose(1, 2, 0, 3, 4).reshape(h * w, c * KERNEL * KERNEL)
    return (cols @ weight.reshape(len(weight), -1).T + bias).T.reshape(len(weight), h, w)


def _max_pool2(x: np.ndarray) -> np.ndarray:
    c, h, w = x.shape
    return x[:, : h // 2 * 2, : w // 2 * 2].reshape(c, h // 2, 2, w // 2, 2).max(axis=(2, 4))


def lenet_forward(state: dict[str, np.ndarray], x: np.ndarray) -> float:
    """The LeNet's logit of 'curved' for one input ``x`` : (2, 56, 56), from its
    ``state_dict`` as arrays (the layer names of ``trajectory_class.LeNet``)."""
    y = x.astype(np.float64)
    n_conv = sum(1 for k in state if k.startswith("features.") and k.endswith(".weight"))
    for i in range(n_conv):  # Conv2d, ReLU, MaxPool2d per stage: modules 3i, 3i+1, 3i+2
        y = _max_pool2(np.maximum(_conv(y, state[f"features.{3 * i}.weight"], state[f"features.{3 * i}.bias"]), 0))
    y = np.maximum(state["classify.1.weight"] @ y.reshape(-1) + state["classify.1.bias"], 0)
    return float((state["classify.3.weight"] @ y + state["classify.3.bias"])[0])


class TrajectoryClassifier:
    """The shipped (or a given) LeNet, ready to call on masks."""

    def __init__(self, path: Path | None = None):
        from recognition.vision.weights import load_arrays, shipped

        data = load_arrays(path or shipped("trajectory.pt"), FORMAT)
        self.config = LeNetConfig.from_dict(data["config"])
        self.state = {k: np.asarray(v, np.float64) for k, v in data["state_dict"].items()}

    def p_curved(self, body: np.ndarray, profiles: np.ndarray) -> float:
        x = crop_body(body, profiles)
        if x is None:
            return 0.5
        return float(1.0 / (1.0 + np.exp(-lenet_forward(self.state, x))))
