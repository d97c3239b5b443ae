"""Mask metrics of the paper's protocol: per-class mask IoU and instance mask AP.

- **Mask IoU per class**: the pixels of all instances of a class, predicted against true,
  intersection over union accumulated over the whole set (so large and small images weigh
  by their pixels); the mean is over the four classes.
- **Instance mask AP at IoU t**: per class, predictions of all images ranked by confidence
  and matched greedily to unmatched true instances of that class at mask IoU >= t; AP is
  the area under the precision envelope (COCO's 101-point interpolation); the mean is over
  the classes that have true instances.
- **False parts per photo** (objectness, beyond the paper): a predicted instance of any
  class with less than half of its pixels on any true instance covers no object (a
  backdrop, a table edge, a distractor); their count over the number of photos added,
  empty photos included.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from recognition.masks import MaskClass

__all__ = ["ON_OBJECT", "MaskScores", "count_false_parts", "mask_iou", "on_object"]

CLASSES = tuple(MaskClass)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape; two empty masks agree
    (1.0). The one mask IoU of the project: metrics, modeling and evaluation use it."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


#: A predicted mask lies on an object when at least this share of its pixels do.
ON_OBJECT = 0.5


def on_object(mask: np.ndarray, objects: np.ndarray) -> bool:
    """Whether a non-empty predicted mask has at least :data:`ON_OBJECT` of its pixels on
    ``objects`` (the union of the true instances); an empty one lies on nothing."""
    area = int(mask.sum())
    return bool(area) and int(np.logical_and(mask, objects).sum()) >= ON_OBJECT * area


def count_false_parts(true: list[tuple[MaskClass, np.ndarray]], pred: list[np.ndarray]) -> int:
    """How many non-empty predicted masks do not lie on an object (:func:`on_object`)."""
    if not pred:
        return 0
    objects = np.zeros(pred[0].shape, bool)
    for _, m in true:
        objects |= m
    return sum(1 for m in pred if m.any() and not on_object(m, objects))


@dataclass
class MaskScores:
    """Accumulates images, then reports ``iou`` and ``ap`` per class and their means."""

    thresholds: tuple[float, ...] = (0.5, 0.7, 0.9)
    inter: dict = field(default_factory=lambda: {c: 0 for c in CLASSES})
    union: dict = field(default_factory=lambda: {c: 0 for c in CLASSES})
    #: per class: list of (score, best IoU per threshold matched?) filled by add()
    detections: dict = field(default_factory=lambda: {c: [] for c in CLASSES})
    n_true: dict = field(default_factory=lambda: {c: 0 for c in CLASSES})
    photos: int = 0
    false_parts: int = 0

    def add(self, true: list[tuple[MaskClass, np.ndarray]], pred: list[tuple[MaskClass, np.ndarray, float]]) -> None:
        """One image: true ``(class, mask)`` and predicted ``(class, mask, score)``."""
        self.photos += 1
        shape = true[0][1].shape if true else (pred[0][1].shape if pred else None)
        if shape is None:
            return
        self.false_parts += count_false_parts(true, [m for _, m, _ in pred])
        for c in CLASSES:
            t = np.zeros(shape, bool)
            p = np.zeros(shape, bool)
            for cls, m in true:
                if cls is c:
                    t |= m
            for cls, m, _ in pred:
                if cls is c:
                    p |= m
            self.inter[c] += int(np.logical_and(t, p).sum())
            self.union[c] += int(np.logical_or(t, p).sum())
            ts = [m for cls, m in true if cls is c]
            ps = sorted([(s, m) for cls, m, s in pred if cls is c], key=lambda x: -x[0])
            self.n_true[c] += len(ts)
            ious = np.array([[mask_iou(m, g) for g in ts] for _, m in ps]).reshape(len(ps), len(ts))
            for thr in self.thresholds:
                taken = np.zeros(len(ts), bool)
                for i, (s, _) in enumerate(ps):
                    ok = False
                    if len(ts):
                        cand = np.where(~taken & (ious[i] >= thr), ious[i], -1)
                        j = int(cand.argmax())
                        if cand[j] >= 0:
                            taken[j] = ok = True
                    self.detections[c].append((thr, s, ok))

    def iou(self) -> dict[str, float]:
        per = {c.value: self.inter[c] / self.union[c] for c in CLASSES if self.union[c]}
        return {**per, "mean": float(np.mean(list(per.values()))) if per else float("nan")}

    def ap(self, thr: float) -> dict[str, float]:
        per = {}
        for c in CLASSES:
            if not self.n_true[c]:
                continue
            dets = sorted([(s, ok) for t, s, ok in self.detections[c] if t == thr], key=lambda x: -x[0])
            tp = np.cumsum([ok for _, ok in dets]) if dets else np.zeros(0)
            fp = np.cumsum([not ok for _, ok in dets]) if dets else np.zeros(0)
            recall = tp / self.n_true[c]
            precision = tp / np.maximum(tp + fp, 1)
            # Precision envelope, sampled at 101 recall points.
            env = np.maximum.accumulate(precision[::-1])[::-1] if len(precision) else precision
            grid = np.linspace(0, 1, 101)
            idx = np.searchsorted(recall, grid, side="left")
            per[c.value] = float(np.mean([env[i] if i < len(env) else 0.0 for i in idx]))
        return {**per, "mean": float(np.mean(list(per.values()))) if per else float("nan")}

    def summary(self) -> dict[str, float]:
        out = {f"iou_{k}": v for k, v in self.iou().items()}
        out["false_parts_per_photo"] = self.false_parts / max(self.photos, 1)
        for thr in self.thresholds:
            out.update({f"ap{int(thr * 100)}_{k}": v for k, v in self.ap(thr).items()})
        return out
