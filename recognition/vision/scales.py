"""Stage 1 at two scales: small objects from a finer look at the whole photo.

Stage 1 sees the photo at 256 px on its longer side, and a second time, enlarged, around
what it found when that is small in the frame (``segment.ZOOM_BELOW``). Neither helps an
object that pass 1 never saw: on held-out photographic scenes, stage 1 at 256 px covers
half of each body under 3% of the frame for only 57-61% of them, and at 512 px for 79-84%
(bodies over 10% of the frame the other way: 94% at 256 px, 78% at 512). Several small
objects on a table are the commonest case, and their joint box is too large for the
second look.

So the same network also looks at the whole photo at 512 px (the fine pass), and each
scale is trusted for the sizes it sees well, as SNIP does (Singh and Davis, *An Analysis
of Scale Invariance in Object Detection*, CVPR 2018): the fine pass gives the instances
under :data:`FINE_BELOW` of the frame that it is sure of (:data:`FINE_MIN_SCORE`; a
background texture enlarged twice looks like parts to the network more often), and a
coarse instance of the same object gives way to them. Everything else comes from the
coarse pass, as before. The constants were chosen on held-out synthetic scenes
(``python bench/calibrate_fine.py``), never on real photos.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from recognition.masks import MaskClass

__all__ = ["FINE_BELOW", "FINE_MIN_SCORE", "FINE_SIDE", "Candidate", "across_scales", "same_object"]

#: The fine pass's longer side (the network's input at twice its training scale, which
#: its scale augmentation, 0.75-2.0, covers).
FINE_SIDE = 512
#: A fine instance is kept when its mask is under this share of the frame's area.
FINE_BELOW = 0.05
#: ... and its score is at least this.
FINE_MIN_SCORE = 0.5
#: An instance is another's object when both are of one layer and at least SAME_COVER of
#: it lies on the other, or their IoU is over SAME_IOU.
SAME_COVER = 0.5
SAME_IOU = 0.3

Candidate = tuple[MaskClass, float, np.ndarray]


def across_scales(coarse: Sequence[Candidate], fine: Sequence[Candidate], below: float = FINE_BELOW) -> list[Candidate]:
    """The instances of both passes, ``(class, score, probability)`` on one working
    image, one per object. The fine pass's (already above its score floor) are taken
    under ``below`` of the frame, most confident first, but not where they lie on a
    coarse instance of at least that size (a large object is the coarse pass's; a piece
    of it seen finely, a label say, is not an object of its own); the coarse pass's
    then, but for those that are a fine instance's object. Without fine instances,
    ``coarse`` unchanged."""
    size = coarse[0][2].size if coarse else (fine[0][2].size if fine else 0)
    masks_c = [p >= 0.5 for _, _, p in coarse]
    large = [(c[0], m) for c, m in zip(coarse, masks_c, strict=True) if m.sum() >= below * size]
    kept: list[tuple[Candidate, np.ndarray]] = []
    for f in sorted(fine, key=lambda f: -f[1]):
        m = f[2] >= 0.5
        if not m.any() or m.sum() >= below * size:
            continue
        if not any(same_object(f[0], m, *k) for k in [*large, *((c[0], km) for c, km in kept)]):
            kept.append((f, m))
    if not kept:
        return list(coarse)
    out = [c for c, m in zip(coarse, masks_c, strict=True) if not any(same_object(c[0], m, k[0], km) for k, km in kept)]
    return out + [k for k, _ in kept]


def same_object(ca: MaskClass, a: np.ndarray, cb: MaskClass, b: np.ndarray) -> bool:
    """Whether the instance ``a`` (class ``ca``) is the object of ``b`` (class ``cb``):
    of one layer, and at least SAME_COVER of ``a`` on ``b`` or their IoU over SAME_IOU."""
    if ca.is_body != cb.is_body:
        return False
    inter = int(np.logical_and(a, b).sum())
    if not inter:
        return False
    na, nb = int(a.sum()), int(b.sum())
    return inter >= SAME_COVER * na or inter > SAME_IOU * (na + nb - inter)
