"""Bodies seen with no profile and nothing to hang from: elongated ones modeled as seen
from the side (about the line they are mirrored about), boxes from their outline.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    straight = squat or axis_mod.follows_line(path2, path2[0], path2[-1] - path2[0], trim=0.0)
    if straight and square:
        return None
    if straight and options.side_tilt:
        plane_n = _tilted_plane(body.mask, path2, k, anchor, plane_n)
    pts3 = onto_plane(path2, anchor, plane_n, k)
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


#: A side view's axis is tilted out of the plane facing the camera by at most this many
#: degrees, in steps of TILT_STEP_DEG ...
TILT_MAX_DEG = 40.0
TILT_STEP_DEG = 2.0
#: ... from the ends whose width across the axis is at least this many pixels (a thinner
#: end's arc is a pixel or two deep whatever the tilt) and this share of the wider end's
#: (a bottle's neck is not its base).
TILT_MIN_WIDTH_PX = 16.0
TILT_END_SHARE = 0.85
#: ... and only for a body whose width is steady to within this ratio at these shares
#: of its length from its wider end (:func:`_steady_side`).
TILT_STEADY_RATIO = 1.12
TILT_STEADY_AT = (0.2, 0.3, 0.4, 0.5)
#: The tilt is kept only where its arcs fit at most this share of the untilted one's
#: error, and to within this many pixels (root mean square).
TILT_MIN_GAIN = 0.5
TILT_MAX_RMS_PX = 1.5


def _tilted_plane(
    mask: np.ndarray, path2: np.ndarray, k: Intrinsics, anchor: np.ndarray, facing: np.ndarray
) -> np.ndarray:
    """The plane (its normal) that a straight side view's axis is lifted onto: the one
    through the image axis whose tilt out of the plane facing the camera (``facing``)
    makes the body's round ends project as the mask's end arcs (:func:`_arc_error`).

    The arcs do not tell which end comes nearer (both bulge outwards); that is taken from
    how objects are photographed, from above: a standing body's
    (:func:`~recognition.modeling.axis.stands`) lower end is the farther, a lying one's
    upper end.
    Returns ``facing`` when no end is wide enough or no tilt fits clearly better."""
    a2 = path2[-1] - path2[0]
    length = float(np.linalg.norm(a2))
    if length < 1e-9:
        return facing
    a2 = a2 / length
    if not _steady_side(mask, path2, np.array([-a2[1], a2[0]])):
        return facing
    mid = 0.5 * (path2[0] + path2[-1])
    ends = _round_ends(mask, [(mid + a2 * 0.35 * length, a2), (mid - a2 * 0.35 * length, -a2)])
    if not ends:
        return facing
    ray = -facing / np.linalg.norm(facing)  # into the scene
    on = onto_plane(np.array([mid, mid + a2]), anchor, facing, k)
    u3 = on[1] - on[0]  # towards +a2, in the plane facing the camera
    u3 /= np.linalg.norm(u3)
    side3 = np.cross(u3, ray)
    # +tilt takes the +a2 end away from the camera; a2 points down the image when a2[1] > 0.
    sign = 1.0 if (a2[1] > 0) == axis_mod.stands(a2) else -1.0

    def tilted(tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """The axis direction and the normal of the plane through it and ``side3``."""
        t = np.radians(tilt_deg)
        a = np.cos(t) * u3 + np.sin(t) * ray
        return a, np.cross(a, side3)

    def error(tilt_deg: float) -> float:
        a, normal = tilted(tilt_deg)
        return float(np.mean([_arc_error(e, k, a, normal, anchor) for e in ends]))

    flat = error(0.0)
    tilts = sign * np.arange(TILT_STEP_DEG, TILT_MAX_DEG + 1e-9, TILT_STEP_DEG)
    errors = [error(float(t)) for t in tilts]
    best = int(np.argmin(errors))
    clear = errors[best] <= min(TILT_MIN_GAIN * flat, TILT_MAX_RMS_PX**2)
    if not clear or best == len(tilts) - 1:
        # No clear fit, or none within the tilts believed: the arcs are something else
        # (an end hidden by an object that is not a part, a rounded base).
        return facing
    _, normal = tilted(float(tilts[best]))
    normal /= np.linalg.norm(normal)
    return normal if normal @ facing > 0 else -normal


def _steady_side(mask: np.ndarray, path2: np.ndarray, n2: np.ndarray) -> bool:
    """Whether a straight body's width is steady (within :data:`TILT_STEADY_RATIO`) from
    0.2 to 0.5 of its length from its wider end: a can's or a bottle's is, a horn's or a
    cone's, tapering all along, is not. Such a body can bend in depth where its outline
    runs straight (a horn curving towards the camera), and its base's arc then tells the
    base's tilt, not the chord's: two generated horns went 3.98% -> 5.08% and 3.01% ->
    5.28% tilted by it."""
    widths = []
    for f in TILT_STEADY_AT:
        row = []
        for p in (path2[0] + f * (path2[-1] - path2[0]), path2[-1] + f * (path2[0] - path2[-1])):
            run = mask_run(mask, p, n2)
            row.append(run[1] - run[0] if run else 0.0)
        widths.append(row)
    w = np.asarray(widths)
    side = w[:, int(np.argmax(w.sum(axis=0)))]
    return bool(side.min() > 0 and side.max() <= TILT_STEADY_RATIO * side.min())


@dataclass(frozen=True)
class RoundEnd:
    """A round end of a body's mask: ``tip`` (2,) its farthest pixel along the axis,
    ``out`` (2,) the unit image direction outwards along the axis, ``across`` square to
    it, ``width`` the mask's width just inside the end's arc, and the arc itself: at
    ``offsets`` across the axis, how far inwards from the tip's line the mask begins
    (``depths``)."""

    tip: np.ndarray
    out: np.ndarray
    across: np.ndarray
    width: float
    offsets: np.ndarray
    depths: np.ndarray


def _round_ends(mask: np.ndarray, inner: list[tuple[np.ndarray, np.ndarray]]) -> list[RoundEnd]:
    """The ends to read an arc from, each given by a point on the axis inside it and the
    unit direction outwards: those as wide as :data:`TILT_MIN_WIDTH_PX` and
    :data:`TILT_END_SHARE` of the widest. The tip is the mask's farthest pixel along the
    axis near its middle line; the width is the run across at 0.6 widths from the tip
    (a neck's, not the body's)."""
    ys, xs = np.nonzero(mask)
    pix = np.column_stack([xs, ys]) + 0.5
    found = []
    for origin, d in inner:
        n = np.array([-d[1], d[0]])
        along, across = (pix - origin) @ d, (pix - origin) @ n
        run = mask_run(mask, origin, n)
        if run is None:
            continue
        for _ in range(2):  # the width near the end, then again from the tip it gives
            width = run[1] - run[0]
            centre_off = 0.5 * (run[0] + run[1])
            band = np.abs(across - centre_off) < 0.25 * width
            if not band.any():
                break
            tip = origin + d * (float(along[band].max()) + 0.5) + n * centre_off
            run = mask_run(mask, tip - d * 0.6 * width, n)
            if run is None:
                break
        else:
            found.append((tip, d, n, run[1] - run[0]))
    widest = max((w for *_, w in found), default=0.0)
    ends = []
    for tip, d, n, w in found:
        if w >= max(TILT_MIN_WIDTH_PX, TILT_END_SHARE * widest):
            rel = pix - tip
            offsets = np.linspace(-0.85, 0.85, 15) * 0.5 * w
            ends.append(RoundEnd(tip, d, n, w, offsets, _nearest_per_offset(rel @ n, -(rel @ d), offsets)))
    return ends


def _arc_error(end: RoundEnd, k: Intrinsics, a: np.ndarray, normal: np.ndarray, point: np.ndarray) -> float:
    """How far (mean square, pixels) ``end``'s arc is from the projection of a circle as
    wide as the end, normal to the axis direction ``a``, centred just inside the end on
    the plane through ``point`` with ``normal``; inf where under 5 offsets compare.

    A round end seen edge-on is a straight cut across the axis; tilted by t, it is half
    an ellipse whose depth grows as sin t, seen from the ray to that end (so under
    perspective each end of a body differs). Only the arc's shape is compared: both
    outlines start at their least depth."""
    inner = k.ray((end.tip - end.out * 0.25 * end.width)[None])[0]
    centre = inner * float(normal @ point) / float(inner @ normal)
    radius = 0.5 * end.width * centre[2] / k.f
    e1 = np.cross(a, end.across.tolist() + [0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)  # under a pixel apart on a wide end
    q = k.project(centre + radius * (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2))) - end.tip
    depths = _nearest_per_offset(q @ end.across, -(q @ end.out), end.offsets)
    ok = np.isfinite(end.depths) & np.isfinite(depths)
    if ok.sum() < 5:
        return np.inf
    seen, model = end.depths[ok], depths[ok]
    return float(np.mean((seen - seen.min() - (model - model.min())) ** 2))


def _nearest_per_offset(x: np.ndarray, u: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """For points at offsets ``x`` across the axis and depths ``u`` inwards from the tip's
    line, the least depth within 0.75 px of each offset ``xq`` (NaN where none is)."""
    out = np.full(len(xq), np.nan)
    for i, x0 in enumerate(xq):
        sel = np.abs(x - x0) < 0.75
        if sel.any():
            out[i] = u[sel].min()
    return out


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
