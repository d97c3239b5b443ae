"""Logistic regression for the calibration scripts: fitted by Newton's method with a
small ridge, scored by the area under the ROC curve.

Small, dependency-free and deterministic: the calibrations fit a dozen weights on a few
thousand rows, and their results are shipped as plain JSON weights.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RIDGE", "auc", "fit", "predict"]

RIDGE = 1e-2


def fit(x: np.ndarray, y: np.ndarray, ridge: float = RIDGE) -> np.ndarray:
    """Ridge-regularized logistic regression by Newton's method: [bias, weights...]."""
    a = np.column_stack([np.ones(len(x)), x])
    w = np.zeros(a.shape[1])
    for _ in range(50):
        p = 1 / (1 + np.exp(-(a @ w)))
        grad = a.T @ (p - y) + ridge * np.r_[0, w[1:]]
        hess = (a * (p * (1 - p))[:, None]).T @ a + ridge * np.diag(np.r_[0, np.ones(len(w) - 1)])
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-9:
            break
    return w


def auc(score: np.ndarray, good: np.ndarray) -> float:
    """Area under the ROC curve: the chance a good one outscores a bad one (ties half)."""
    pos, neg = score[good], score[~good]
    if not len(pos) or not len(neg):
        return float("nan")
    wins = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(wins / (len(pos) * len(neg)))


def predict(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    return 1 / (1 + np.exp(-(w[0] + x @ w[1:])))
