"""Stage 1's look at each group of objects apart (built and measured; off by default).

The second look (``segment.ZOOM_BELOW``) crops one square around everything stage 1
found. On a table with a few small objects apart, or one object with a stray instance
far from it, that joint box is most of the frame and the second look is not taken, so an
object of 3% of the frame is seen at 256 px only, a few dozen pixels across. (On an
evaluation photo of tins on an office table the network finds a tin's lid but not its
side that way, and both in a crop of the tin.)

So, when the joint box is too large, each group of instances that the objectness test
keeps and that score at least ``segment.LOOKS`` gets a look of its own: instances whose
boxes, grown by ``ZOOM_MARGIN``, touch are one group; a group's square crop is scaled to
the network's input, as the second look's is; the look's instances replace those they
are and join the rest (``scales.across_scales``, the look trusted at every size). A look
is for its group's objects: an instance of it that reaches the crop's edge where the
photo goes on is a piece of something beyond the crop (a wall, the table's edge), and
one mostly outside the group's grown box is the background around it; both are left
out. At most :data:`MAX_LOOKS`
groups are looked at, the most confident first. A look never enlarges the photo: its
crop holds at least the network's input in photo pixels, so what it adds is detail the
coarse pass scaled away, never a blurred enlargement (allowed to enlarge, on 256-px
scenes, the looks cost the photographic held-out set AP and added false parts).

``python bench/calibrate_looks.py`` scores seed scores on held-out synthetic scenes at
640 px, never on real photos; every one raised mean IoU and AP on both sets and added
false parts on both, so by the calibrations' rule the looks are off (docs/recognition.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from recognition.vision.scales import Candidate

__all__ = ["EDGE_PX", "MAX_LOOKS", "Look", "look_boxes", "of_look"]

#: At most this many looks per photo (each is a pass of stage 1 and the refinement of
#: what it finds).
MAX_LOOKS = 3
#: A look's instance within this many working pixels of a crop edge inside the photo
#: reaches beyond the crop.
EDGE_PX = 2
#: A look's instance is one of the objects it was made for when at least this share of
#: it lies in their grown box.
IN_GROUP = 0.5


class Look(NamedTuple):
    """A look: its square crop ``(x0, y0, side)`` and the box ``(x0, y0, x1, y1)`` of the
    instances it is made for, grown by the margin, both in working pixels."""

    crop: tuple[float, float, float]
    box: tuple[float, float, float, float]


def look_boxes(
    found: Sequence[Candidate],
    margin: float,
    below: float,
    min_share: float,
    *,
    min_score: float,
    min_side: float = 0.0,
) -> list[Look]:
    """The looks, one per group of the instances
    of ``found`` scoring at least ``min_score`` whose boxes grown by ``margin`` of their
    longer side touch; the most confident group first, at most :data:`MAX_LOOKS`. A
    group whose crop would be ``below`` of the frame's longer side or more gains nothing
    and gets none; a crop is at least ``min_share`` of it."""
    if not found:
        return []
    h, w = found[0][2].shape
    groups: list[tuple[float, np.ndarray]] = []  # (best score, box x0 y0 x1 y1)
    for _, score, prob in sorted(found, key=lambda f: -f[1]):
        ys, xs = np.nonzero(prob >= 0.5)
        if score < min_score or not len(xs):
            continue
        box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        groups.append((score, box))
    merged = True
    while merged:  # union the groups whose grown boxes touch, until none do
        merged = False
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                if _touch(_grown(groups[i][1], margin), _grown(groups[j][1], margin)):
                    a, b = groups[i][1], groups[j][1]
                    box = np.array([min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])])
                    groups[i] = (max(groups[i][0], groups[j][0]), box)
                    del groups[j]
                    merged = True
                    break
            if merged:
                break
    out = []
    for _, box in sorted(groups, key=lambda g: -g[0]):
        side = max(max(box[2] - box[0], box[3] - box[1]) * (1 + 2 * margin), min_share * max(h, w), min_side)
        if side >= below * max(h, w):
            continue
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        g = _grown(box, margin)
        out.append(Look((cx - side / 2, cy - side / 2, side), (g[0], g[1], g[2], g[3])))
    return out[:MAX_LOOKS]


def _grown(box: np.ndarray, margin: float) -> np.ndarray:
    d = margin * max(box[2] - box[0], box[3] - box[1])
    return box + np.array([-d, -d, d, d])


def _touch(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3])


def of_look(prob: np.ndarray, look: Look) -> bool:
    """Whether an instance ``prob`` (working pixels) that ``look`` found is one of the
    objects it was made for: not reaching an edge of its crop that lies inside the photo
    (a piece of something beyond it), and at least :data:`IN_GROUP` of it in their box
    (not the background around them)."""
    ys, xs = np.nonzero(prob >= 0.5)
    if not len(xs):
        return False
    h, w = prob.shape
    x0, y0, side = look.crop
    x1, y1 = x0 + side, y0 + side
    if (
        (x0 > 0 and xs.min() <= x0 + EDGE_PX)
        or (y0 > 0 and ys.min() <= y0 + EDGE_PX)
        or (x1 < w and xs.max() >= x1 - 1 - EDGE_PX)
        or (y1 < h and ys.max() >= y1 - 1 - EDGE_PX)
    ):
        return False
    bx0, by0, bx1, by1 = look.box
    inside = (xs >= bx0) & (xs < bx1) & (ys >= by0) & (ys < by1)
    return bool(inside.mean() >= IN_GROUP)
