"""Objectness: is a predicted instance on an object, or on the background? (issue 15)

GeoNet's instance score (its centre's heat times its mean foreground probability) was
learned on scenes where whatever differs from a procedural backdrop is a part, so on
photographs a white backdrop, a wall or a table edge can score like a part. The score
does not separate them: raising its threshold to 0.2 cuts false parts on held-out
photographic scenes from 0.88 to 0.14 per photo, but the mean mask IoU from 0.51 to 0.48.

This stage weighs evidence the score leaves out, per refined instance, at the working
resolution (:data:`FEATURES`):

- ``score``: the logit of the network's score;
- ``certainty``: the mean refined probability inside the mask (a backdrop's refined
  mask is a soft, uncertain one);
- ``area``: the log of the mask's share of the frame;
- ``border``: the share of the mask's outline that is the frame's edge (backdrops,
  walls and tables run off the frame; an object seldom does on most of its outline);
- ``contrast``: the colour difference between the mask and a ring around it, in units
  of their colour spread (a part stands out from what is around it);
- ``colours``: how little the colour histograms of mask and ring overlap (one minus
  their Bhattacharyya coefficient: a printed label differs from a wall in its mix of
  colours even where their mean colours agree);
- ``texture``: the log ratio of the edge density inside the mask to that of the ring
  (texture alone must not make a part: a patch of wood grain is as busy as its ring);
- ``outline``: the log ratio of the image's gradient along the mask's outline to that
  inside mask and ring (a part's outline follows an image boundary);
- ``solidity``: the mask's area over its convex hull's (swept parts are near convex;
  leftover background is ragged);
- ``profile`` and ``cuboid``: the instance's class;
- ``partner``: how much of an instance of the other layer it shares (a body holding its
  profile, a profile on its body);
- ``beside``: the share of its ring on other bodies (a handle or a spout, which has no
  profile of its own, is held by the body it joins).

A logistic model of these is fitted on synthetic scenes no network saw, default and
photographic, at the networks' 256 px and at an ordinary photo's 640 px with the looks at
objects apart among the proposals (``python bench/calibrate_objectness.py --sizes 256,640
--looks 0.1``; never on the real photos), and shipped with its provenance and threshold
in ``objectness.json`` beside this module.
Instances below the threshold are dropped before the layer rules are applied.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from recognition.masks import MaskClass

__all__ = ["FEATURES", "Objectness", "instance_features", "proposal_features", "shipped_objectness"]

FEATURES = (
    "score",
    "certainty",
    "area",
    "border",
    "contrast",
    "colours",
    "texture",
    "outline",
    "solidity",
    "profile",
    "cuboid",
    "partner",
    "beside",
)
#: The ring around a mask is this share of the square root of its area wide (at least
#: 2 px): wide enough to see what surrounds a small part, narrow enough to stay near it.
RING_SHARE = 0.15


def _logit(p: float) -> float:
    p = min(max(p, 1e-4), 1 - 1e-4)
    return math.log(p / (1 - p))


def _ring(mask: np.ndarray, width: int) -> np.ndarray:
    import cv2

    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * width + 1, 2 * width + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool) & ~mask


def _outline(mask: np.ndarray) -> np.ndarray:
    """The mask's outline, less where the edge of ``mask``'s array cuts it."""
    import cv2

    # erode's default border counts the outside as set, so the array's edge is no outline.
    return mask & ~cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def _on_frame(mask: np.ndarray) -> int:
    """How many of the mask's pixels lie on the frame's edge (where the frame, not the
    object, ends it)."""
    return int(mask[0].sum() + mask[-1].sum() + mask[1:-1, 0].sum() + mask[1:-1, -1].sum())


def _solidity(mask: np.ndarray) -> float:
    import cv2

    pts = cv2.findNonZero(mask.astype(np.uint8))
    hull = cv2.contourArea(cv2.convexHull(pts)) if pts is not None and len(pts) >= 3 else 0.0
    return float(min(1.0, mask.sum() / hull)) if hull > 0 else 1.0


def _colour_contrast(lab: np.ndarray, inside: np.ndarray, ring: np.ndarray) -> float:
    a, b = lab[inside], lab[ring]
    if len(a) < 2 or len(b) < 2:
        return 0.0
    spread = math.sqrt(float(a.var(0).sum() + b.var(0).sum()) + 25.0)
    return float(np.linalg.norm(a.mean(0) - b.mean(0)) / spread)


def _histogram_distance(lab: np.ndarray, inside: np.ndarray, ring: np.ndarray) -> float:
    """One minus the Bhattacharyya coefficient of the two regions' coarse CIELAB histograms."""
    if not inside.any() or not ring.any():
        return 0.0
    # OpenCV's 8-bit CIELAB spans 0..255 on each channel; 4 bins a channel.
    bins = np.clip(lab.astype(np.int32) // 64, 0, 3)
    code = bins[..., 0] * 16 + bins[..., 1] * 4 + bins[..., 2]
    a = np.bincount(code[inside], minlength=64) / inside.sum()
    b = np.bincount(code[ring], minlength=64) / ring.sum()
    return float(1.0 - np.sqrt(a * b).sum())


def instance_features(
    cls_is_profile: bool,
    cls_is_cuboid: bool,
    score: float,
    prob: np.ndarray,
    others: Sequence[np.ndarray],
    lab: np.ndarray,
    maps: dict[str, np.ndarray],
    bodies: Sequence[np.ndarray] = (),
) -> dict[str, float] | None:
    """One refined instance's evidence (:data:`FEATURES`), or None when its mask is empty.

    ``prob`` (H, W): its refined probability at the working resolution; ``others``: the
    masks of the other layer's instances; ``bodies``: those of the other bodies; ``lab``:
    the working image in CIELAB, float32; ``maps``:
    :func:`~recognition.vision.refine.image_maps` of the working image."""
    mask = prob >= 0.5
    area = int(mask.sum())
    if not area:
        return None
    h, w = mask.shape
    width = max(2, round(RING_SHARE * math.sqrt(area)))
    ys, xs = np.nonzero(mask)
    y0, y1 = max(0, ys.min() - width - 1), min(h, ys.max() + width + 2)
    x0, x1 = max(0, xs.min() - width - 1), min(w, xs.max() + width + 2)
    m = mask[y0:y1, x0:x1]
    ring = _ring(m, width)
    edge, contour = maps["edge"][y0:y1, x0:x1], maps["contour"][y0:y1, x0:x1]
    # The mask meets the crop's edge only where the frame clipped the crop, so no
    # outline is read along the frame's edge.
    line = _outline(m)
    on_frame = _on_frame(mask)
    near = m | ring
    edge_in = float(edge[m].mean())
    edge_ring = float(edge[ring].mean()) if ring.any() else edge_in
    along = float(contour[line].mean()) if line.any() else 0.0
    return {
        "score": _logit(score),
        "certainty": float(prob[mask].mean()),
        "area": math.log(area / (h * w)),
        "border": on_frame / max(1, on_frame + int(line.sum())),
        "contrast": _colour_contrast(lab[y0:y1, x0:x1], m, ring),
        "colours": _histogram_distance(lab[y0:y1, x0:x1], m, ring),
        "texture": math.log((edge_in + 0.01) / (edge_ring + 0.01)),
        "outline": math.log((along + 0.02) / (float(contour[near].mean()) + 0.02)),
        "solidity": _solidity(m),
        "profile": float(cls_is_profile),
        "cuboid": float(cls_is_cuboid),
        "partner": _partner(mask, others, cls_is_profile),
        "beside": _beside(ring, [b[y0:y1, x0:x1] for b in bodies]),
    }


def _beside(ring: np.ndarray, bodies: Sequence[np.ndarray]) -> float:
    if not ring.any() or not bodies:
        return 0.0
    held = np.logical_or.reduce(list(bodies)) & ring
    return float(held.sum() / ring.sum())


def proposal_features(
    probs: Sequence[tuple[MaskClass, float, np.ndarray]], rgb: np.ndarray, maps: dict[str, np.ndarray]
) -> list[dict[str, float] | None]:
    """:func:`instance_features` of each refined ``(class, score, prob)`` of one working
    image ``rgb`` (H, W, 3) uint8 with its maps."""
    import cv2

    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    masks = [p >= 0.5 for _, _, p in probs]
    out = []
    for k, (c, s, p) in enumerate(probs):
        others = [o for (oc, _, _), o in zip(probs, masks, strict=True) if oc.is_body == (not c.is_body)]
        bodies = [o for j, ((oc, _, _), o) in enumerate(zip(probs, masks, strict=True)) if oc.is_body and j != k]
        out.append(instance_features(not c.is_body, not c.is_cylinder, s, p, others, lab, maps, bodies))
    return out


def _partner(mask: np.ndarray, others: Sequence[np.ndarray], is_profile: bool) -> float:
    """A profile: the largest share of it on one body; a body: the largest share of one
    profile on it."""
    best = 0.0
    for o in others:
        inter = np.logical_and(mask, o).sum()
        den = mask.sum() if is_profile else o.sum()
        if den:
            best = max(best, float(inter / den))
    return best


@dataclass(frozen=True)
class Objectness:
    """A logistic model over :data:`FEATURES`; ``threshold``: the least probability of an
    instance kept."""

    weights: dict[str, float]
    threshold: float

    def __call__(self, features: dict[str, float]) -> float:
        z = self.weights["bias"] + sum(self.weights[k] * features[k] for k in FEATURES)
        return 1.0 / (1.0 + math.exp(-max(-30.0, min(30.0, z))))

    @classmethod
    def from_dict(cls, data: dict) -> Objectness:
        return cls({k: float(v) for k, v in data["weights"].items()}, float(data["threshold"]))


@lru_cache(maxsize=1)
def shipped_objectness() -> Objectness:
    """The shipped model (``objectness.json`` beside this module)."""
    from autosweep_cad.errors import WeightsError

    path = resources.files("recognition.vision").joinpath("objectness.json")
    if not path.is_file():
        raise WeightsError(
            str(path), "the objectness model is missing (reinstall, or: python bench/calibrate_objectness.py)"
        )
    return Objectness.from_dict(json.loads(path.read_text()))
