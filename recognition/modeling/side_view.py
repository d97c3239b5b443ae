"""Bodies seen with no profile and nothing to hang from: elongated ones modeled as seen
from the side (about the line they are mirrored about), boxes from their outline.
"""

from __future__ import annotations

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import (
    PartKind,
)
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance
from recognition.modeling import axis as axis_mod
from recognition.modeling.axis import pixel_axes
from recognition.modeling.body import box_sweep, extend_to_boundary
from recognition.modeling.box_fit import fit_box
from recognition.modeling.fitted import Fitted
from recognition.modeling.options import ModelingOptions
from recognition.modeling.planes import ends_hidden, given_plane, lift_in_best_plane, onto_plane, plane_candidates
from recognition.modeling.profile_fit import (
    REFERENCE_DEPTH,
    Rect3D,
    fit_quad,
)
from recognition.modeling.sweep import SweptAxis, mask_run, sweep_axis

#: A profile-less body is modeled from the side only when its axis is at least this many
#: times longer than it is wide.
SIDE_VIEW_MIN_ELONGATION = 1.8


def fit_side_view(
    body: Instance, k: Intrinsics, square: bool = False, options: ModelingOptions = ModelingOptions()
) -> Fitted | None:
    """A cylinder body with no visible profile and nothing to attach to (a bottle or a
    horn seen from the side): its skeleton, carried to both ends, lifted onto the plane
    through its centre that faces the camera, with round sections sized to the mask.

    ``square``: a bent cuboid bar seen from the side, with square sections (the mask
    tells one side of them only); None if its skeleton is straight (that is a box, for
    :func:`fit_box_side`)."""
    ys, xs = np.nonzero(body.mask)
    centre2 = np.array([xs.mean(), ys.mean()]) + 0.5
    far = np.array([xs.min(), ys.min()]) + 0.5  # any start: the pruned path has two ends
    path2 = axis_mod.skeleton_path(body.mask, far)
    if len(path2) < 4:
        return None
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 60), 3.0)
    path2 = extend_to_boundary(path2, body.mask)
    path2 = extend_to_boundary(path2[::-1], body.mask)[::-1]
    length_px = float(np.linalg.norm(np.diff(path2, axis=0), axis=1).sum())
    width_px = _width_across(body.mask, path2)
    squat = length_px < SIDE_VIEW_MIN_ELONGATION * width_px
    if squat:
        # A squat body's skeleton runs across it: its axis is the line it is mirrored
        # about instead (a lamp's shade or a pot seen from the side), if it has one.
        mirror = None if square else mirror_axis(body.mask)
        if mirror is None:
            return None
        path2 = mirror
        width_px = _width_across(body.mask, path2)
    ray_c = k.ray(centre2[None])[0]
    plane_n = -ray_c / np.linalg.norm(ray_c)
    anchor = ray_c * REFERENCE_DEPTH
    pts3 = onto_plane(path2, anchor, plane_n, k)
    straight = squat or axis_mod.follows_line(path2, path2[0], path2[-1] - path2[0], trim=0.0)
    if straight and square:
        return None
    if straight:
        pts3 = pts3[[0, -1]]
    r0 = 0.5 * width_px * REFERENCE_DEPTH / k.f
    chord = pts3[-1] - pts3[0]
    if np.linalg.norm(chord) < 1e-9:
        return None
    if straight:
        swept = sweep_axis(pts3, body.mask, k, ref=plane_n, size0=r0, hold_end=False)
    else:
        # The plane may turn about the chord, as a profile's plane turns about its axis.
        normals = plane_candidates(chord / np.linalg.norm(chord), plane_n)
        if options.bend_plane is not None:
            normals = given_plane(options.bend_plane, plane_n)
        elif square and options.plane_search:
            # No end face was seen: no plane that turns one to the camera is the bar's.
            normals = ends_hidden(path2, pts3[0], normals, k) or normals
        swept, plane_n = lift_in_best_plane(
            path2,
            pts3[0],
            normals if options.plane_search else normals[:1],
            body.mask,
            k,
            1.0 if square else r0,
            (r0, r0) if square else None,
            capped_start=False,
            hold_end=False,
            recentre=options.recentre,
        )
    if not square:
        sizes = swept.sizes.copy()
        sizes[0] = sizes[1]
        return Fitted(body, PartKind.CYLINDER, SweptAxis(swept.centres, swept.tangents, sizes), plane_n, straight, None)
    sizes = swept.sizes / swept.sizes[1]
    sizes[0] = 1.0
    rect = Rect3D.square_across(swept.centres[0], swept.tangents[0], plane_n, 2 * r0 * float(swept.sizes[1]))
    return Fitted(body, PartKind.CUBOID, SweptAxis(swept.centres, swept.tangents, sizes), plane_n, False, rect)


def _width_across(mask: np.ndarray, path2: np.ndarray) -> float:
    """The mask's width (pixels) across the path at its middle, square to the path there."""
    mid = len(path2) // 2
    d2 = path2[min(mid + 2, len(path2) - 1)] - path2[max(mid - 2, 0)]
    d2 /= max(np.linalg.norm(d2), 1e-12)
    run = mask_run(mask, path2[mid], np.array([-d2[1], d2[0]]))
    return (run[1] - run[0]) if run else 4.0


def mirror_axis(mask: np.ndarray) -> np.ndarray | None:
    """The ends (2, 2) of the line through the mask's centre that it is most nearly
    mirrored about, of its two principal directions; None if neither mirrors at least
    :data:`MIRROR_MIN_OVERLAP` of it. A body mirrored about both (a cylinder's rectangle)
    takes the one nearer the image's vertical: objects mostly stand."""
    axes = pixel_axes(mask, 20)
    if axes is None:
        return None
    pts, c, vt = axes
    rel = pts - c
    h, w = mask.shape
    scores = []
    for d in vt:
        n = np.array([-d[1], d[0]])
        mirrored = pts - 2.0 * np.outer(rel @ n, n)
        j, i = np.floor(mirrored).astype(int).T
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        scores.append(float(np.mean(ok & mask[np.clip(i, 0, h - 1), np.clip(j, 0, w - 1)])))
    best = int(np.argmax(scores))
    if abs(scores[0] - scores[1]) < MIRROR_TIE:
        best = int(np.argmax(np.abs(vt[:, 1])))
    if scores[best] < MIRROR_MIN_OVERLAP:
        return None
    d = vt[best]
    on = np.abs(rel @ np.array([-d[1], d[0]])) <= 1.0  # pixels on the line itself
    along = rel[on] @ d
    return c + np.outer(np.linspace(along.min(), along.max(), 20), d)


#: A squat profile-less body is round about a line when mirroring it there lands this
#: share of its pixels back on it ...
MIRROR_MIN_OVERLAP = 0.9


#: ... and it is mirrored about both of its principal directions when their shares are
#: this close.
MIRROR_TIE = 0.02


#: A profile-less cuboid body narrower than this (pixels) is too small to tell a box.
BOX_SIDE_MIN_PX = 8


def fit_box_side(body: Instance, k: Intrinsics) -> Fitted | None:
    """A cuboid body with no visible profile (a book or a box whose top is at eye level):
    a box whose top face is seen edge-on, as the body outline's upper rim, fitted to the
    body like a box with a profile (:func:`recognition.modeling.box_fit.fit_box`)."""
    mask = body.mask
    cols = np.flatnonzero(mask.any(axis=0))
    if min(len(cols), int(mask.any(axis=1).sum())) < BOX_SIDE_MIN_PX:
        return None
    top = np.argmax(mask[:, cols], axis=0)
    rim = np.zeros_like(mask)
    for dy in range(2):  # a strip two pixels thick along the upper outline
        rim[np.minimum(top + dy, mask.shape[0] - 1), cols] = True
    rim &= mask
    try:
        quad = fit_quad(rim, body.source)
        rect, length, taper = fit_box(quad, rim, mask, k)
    except BadInputError:
        return None
    a, ref = -rect.normal, rect.v
    start = rect.centre
    return Fitted(body, PartKind.CUBOID, box_sweep(mask, k, start, a, ref, length, taper, rect), ref, True, rect)
