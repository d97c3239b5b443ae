"""From GeoNet's heads to instances: group each layer's pixels around predicted centres.

Panoptic-DeepLab's bottom-up grouping. Centres are the local maxima of the heat map; every
foreground pixel votes with its offset for a point, and joins the centre nearest to that
point. A foreground region that no centre claims (a heat map that missed a small part)
becomes an instance per connected component, so no predicted pixel is lost.

Each instance gets a class (the larger mean class probability over its pixels) and a
confidence: its centre's heat times its mean foreground probability, the score that
instance AP ranks by.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F

from recognition.masks import MaskClass
from recognition.vision.geonet import OFFSET_SCALE

__all__ = ["LAYERS", "MASK_CLASS", "Proposal", "group_layer", "heads_to_instances"]


@dataclass(frozen=True)
class Proposal:
    """One predicted instance at the network's resolution.

    ``mask`` (H, W) bool; ``prob`` (H, W) float32, the probability of its class inside its
    region and 0 elsewhere (what the refinement stage sharpens); ``cls`` 1 cylinder or 2
    cuboid; ``layer`` 0 body or 1 profile.
    """

    layer: int
    cls: int
    score: float
    mask: np.ndarray
    prob: np.ndarray


def group_layer(
    logits: torch.Tensor,
    heat_logit: torch.Tensor,
    offset: torch.Tensor,
    *,
    layer: int,
    threshold: float = 0.1,
    window: int = 9,
    top_k: int = 24,
    min_area: int = 12,
) -> list[Proposal]:
    """Instances of one layer. ``logits`` (3, H, W), ``heat_logit`` (H, W), ``offset`` (2, H, W)."""
    prob = torch.softmax(logits, 0)
    # prob.argmax(0) > 0, written as comparisons: the same pixels, several times faster
    # than a reduction across the class axis at the fine pass's 512 x 512.
    fg = (prob[1] > prob[0]) | (prob[2] > prob[0])
    if not bool(fg.any()):
        return []
    heat = torch.sigmoid(heat_logit)
    # The window's maximum as a row pass then a column pass (the same maximum, a fraction
    # of the work of the square window).
    r = window // 2
    pooled = F.max_pool2d(F.max_pool2d(heat[None, None], (1, window), 1, (0, r)), (window, 1), 1, (r, 0))[0, 0]
    peaks = (heat == pooled) & (heat > threshold)
    ys, xs = torch.nonzero(peaks, as_tuple=True)
    scores = heat[ys, xs]
    order = torch.argsort(scores, descending=True)[:top_k]
    ys, xs, scores = ys[order], xs[order], scores[order]

    h, w = fg.shape
    py, px = torch.nonzero(fg, as_tuple=True)
    vote_x = px.float() + offset[0, py, px] * OFFSET_SCALE
    vote_y = py.float() + offset[1, py, px] * OFFSET_SCALE
    label = torch.full((h, w), -1, dtype=torch.long)
    if len(ys):
        d = (vote_x[:, None] - xs[None].float()) ** 2 + (vote_y[:, None] - ys[None].float()) ** 2
        label[py, px] = d.argmin(1)
    label_np = label.numpy()
    prob_np = prob.numpy()
    fg_np = fg.numpy()
    centre_scores = scores.tolist()

    # Foreground no centre claimed: one instance per connected piece.
    import cv2

    orphans = fg_np & (label_np < 0)
    if orphans.any():
        n, comp = cv2.connectedComponents(orphans.astype(np.uint8), connectivity=8)
        for k in range(1, n):
            label_np[comp == k] = len(centre_scores)
            centre_scores.append(threshold)

    out: list[Proposal] = []
    for k, centre in enumerate(centre_scores):
        mask = label_np == k
        area = int(mask.sum())
        if area < min_area:
            continue
        mean_cls = prob_np[1:, mask].mean(1)
        cls = int(mean_cls.argmax()) + 1
        fg_prob = prob_np[1:, mask].sum(0).mean()
        region = np.where(mask, prob_np[cls], 0.0).astype(np.float32)
        out.append(Proposal(layer=layer, cls=cls, score=float(centre * fg_prob), mask=mask, prob=region))
    return sorted(out, key=lambda p: -p.score)


#: GeoNet's two output layers, in head order.
LAYERS = ("body", "profile")
#: (layer, class index) of a head -> the mask class of its instances.
MASK_CLASS = {
    (0, 1): MaskClass.CYLINDER_BODY,
    (0, 2): MaskClass.CUBOID_BODY,
    (1, 1): MaskClass.CYLINDER_PROFILE,
    (1, 2): MaskClass.CUBOID_PROFILE,
}


def heads_to_instances(
    out: dict[str, torch.Tensor], index: int = 0
) -> list[tuple[MaskClass, np.ndarray, float, np.ndarray]]:
    """Group one image's heads into ``(class, mask, score, prob)`` at the network's resolution."""
    found = []
    for layer, name in enumerate(LAYERS):
        props = group_layer(
            out[name][index], out["center"][index, layer], out["offset"][index, 2 * layer : 2 * layer + 2], layer=layer
        )
        found += [(MASK_CLASS[layer, p.cls], p.mask, p.score, p.prob) for p in props]
    return found
