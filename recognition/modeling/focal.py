"""The focal length when neither the user nor EXIF gives it: a rectangle's vanishing
points where they are finite, else a typical camera's.
"""

from __future__ import annotations

import math

import numpy as np

from autosweep_cad.errors import BadInputError
from recognition.masks import MaskSet
from recognition.modeling.profile_fit import (
    fit_quad,
    focal_from_quad,
)

#: A focal length from a rectangle's vanishing points is believed within this vertical FoV.
FOV_RANGE_DEG = (20.0, 80.0)

#: Focal length over the image's long side when the image cannot tell it: COLMAP's default
#: for unknown intrinsics (a long-side FoV of 45 degrees).
DEFAULT_FOCAL_PER_SIDE = 1.2


def estimate_focal(masks: MaskSet, labels, cx: float, cy: float) -> float:
    """Focal length (pixels, at the masks' resolution) for masks with no camera given.

    A rectangle's orthogonal vanishing directions fix it where there is one. Otherwise it
    is COLMAP's default for a camera with unknown intrinsics, 1.2 x the image's long side
    (a long-side FoV of 45 degrees), because nothing else measured here does better:

    - the FoV whose fitted model best matches the masks' silhouette (what this did
      before, at 17 fits per photo): over 20-80 degrees the silhouette IoU changes, by
      0.075 in the median scene, but not in step with the truth. Its best FoV has a
      median focal error of 43% where this default has 25%, on the 58 benchmark scenes
      without a rectangle (``python bench/bench_focal_cue.py``);
    - a profile and its body's far rim as two parallel circles (the rim is half an
      ellipse and fits too loosely), and the paper's E_f, the projected normal against the
      body's image axis (flat, so unobservable, for objects near the image centre: flat on
      16 of 16 test scenes); see docs/modeling.md.
    """
    rect_f = []
    for body in masks.bodies:
        for p in labels.profiles_of[body.name]:
            if not p.cls.is_cylinder:
                try:
                    f = focal_from_quad(fit_quad(p.mask, p.source), cx, cy)
                except BadInputError:
                    f = None
                if f is not None:
                    fov = 2 * math.degrees(math.atan(0.5 * masks.height / f))
                    if FOV_RANGE_DEG[0] <= fov <= FOV_RANGE_DEG[1]:
                        rect_f.append(f)
    if rect_f:
        return float(np.median(rect_f))
    return DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height)
