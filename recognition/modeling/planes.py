"""Lifting an image path onto a 3D plane: the planes tried about a profile's axis, the
ray-plane lift, and the choice of the plane: from the tube's widths where a constant
section explains them (:func:`constant_section_plane`), else the plane whose sweep has
the steadiest sizes.
"""

from __future__ import annotations

import math

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics
from recognition.modeling.axis import arc_length
from recognition.modeling.sweep import SweptAxis, mask_runs, sweep_axis

#: Trajectory planes tried for a curved cylinder: the camera-facing plane through the
#: profile's axis turned about that axis by these angles (degrees), the facing one first.
PLANE_TURNS_DEG = tuple(sorted(range(-70, 71, 10), key=abs))


#: A plane that comes within this angle (degrees) of containing a ray of the path lifts it
#: ill-conditioned (depths run off to infinity); it is not tried.
PLANE_GRAZE_DEG = 8.0


#: The end of a sweep whose outline is its end cap, not its sides: left out of the size
#: trend that judges a plane.
PLANE_TREND_END = 0.2


def plane_candidates(a: np.ndarray, ref: np.ndarray) -> list[np.ndarray]:
    """Normals of the planes through the axis direction ``a``: ``ref`` (facing the
    camera) turned about ``a``."""
    side = np.cross(a, ref)
    return [math.cos(t) * ref + math.sin(t) * side for t in np.radians(PLANE_TURNS_DEG)]


def given_plane(normal: tuple[float, float, float], toward: np.ndarray) -> list[np.ndarray]:
    """A given bend plane (``ModelingOptions.bend_plane``, a diagnostic) as the one
    candidate, its normal on the side of ``toward`` as the searched ones are."""
    n = np.asarray(normal, dtype=float)
    return [n if n @ toward >= 0 else -n]


#: An end face counts as turned to the camera when its outward normal is more than this
#: many degrees off square to the view ray there.
END_SEEN_DEG = 15.0


def ends_hidden(
    path2: np.ndarray, start: np.ndarray, normals: list[np.ndarray], k: Intrinsics, *, first: bool = True
) -> list[np.ndarray]:
    """The planes, of ``normals`` through ``start``, in whose lift the tube's last end
    (and with ``first`` its first end too) does not turn its face towards the camera: a
    face no mask showed. A rectangular section's widths hardly tell a bar's plane, and
    this rules out some of those its widths cannot."""
    kept = []
    limit = math.sin(math.radians(END_SEEN_DEG))
    for n in normals:
        pts3 = lift(path2, start, n, k)
        if pts3 is None:
            continue
        ends = [(pts3[-1], pts3[-4])] + ([(pts3[0], pts3[3])] if first else [])
        if all(float((e - inner) @ -e) <= limit * np.linalg.norm(e - inner) * np.linalg.norm(e) for e, inner in ends):
            kept.append(n)
    return kept


def onto_plane(path2: np.ndarray, point: np.ndarray, normal: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Where the rays through the image points ``path2`` meet the plane through ``point``
    with ``normal`` (camera frame, unchecked)."""
    rays = k.ray(path2)
    return rays * ((normal @ point) / (rays @ normal))[:, None]


def image_step(k: Intrinsics, p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The image direction (unnormalized) in which the point ``p`` moves along ``d``."""
    q = k.project(np.array([p, p + d * 1e-3 * np.linalg.norm(p)]))
    return q[1] - q[0]


def lift(path2: np.ndarray, start: np.ndarray, normal: np.ndarray, k: Intrinsics) -> np.ndarray | None:
    """The image path lifted onto the plane through ``start`` with ``normal``, starting at
    ``start``; None where a ray meets the plane behind the camera or too obliquely."""
    rays = k.ray(path2)
    cos_min = math.sin(math.radians(PLANE_GRAZE_DEG))
    if np.any(np.abs(rays @ normal) < cos_min * np.linalg.norm(rays, axis=1)):
        return None
    pts3 = onto_plane(path2, start, normal, k)
    if np.any(pts3[:, 2] <= 0):
        return None
    pts3[0] = start
    return pts3


def _size_roughness(swept: SweptAxis, capped_start: bool = True) -> float:
    """How far the sizes stray from a linear trend along the axis (relative RMS).

    One view cannot tell the depth of a curved axis: every plane through the profile's
    axis lifts the image path to a curve that projects onto it. The plane changes the
    depths along the path, and the sizes fitted to the mask's width scale with depth, so
    only near the true plane do they follow the slow, steady change of a swept section
    (a pipe's constant radius, a horn's taper). ``capped_start``: the first frame is the
    fitted profile; else the start is an end seen from the side, left out like the end."""
    c = swept.centres
    s = arc_length(c)
    keep = s <= (1 - PLANE_TREND_END) * s[-1]
    if not capped_start:
        keep &= s >= PLANE_TREND_END * s[-1]
    if keep.sum() < 4:
        return math.inf
    sizes = swept.sizes[keep]
    fit = np.polyval(np.polyfit(s[keep], sizes, 1), s[keep])
    return float(np.sqrt(np.mean((sizes - fit) ** 2)) / max(float(np.mean(sizes)), 1e-12))


#: The constant-section reading of a curved tube's widths (:func:`constant_section_plane`)
#: leaves out this share of the path at each end (the end caps, and the profile) ...
CONSTANT_TRIM = 0.15
#: ... fits again without this share of its worst frames (a bend, whose run across the
#: path cuts the tube obliquely and is too wide) ...
CONSTANT_DROP = 0.2
#: ... and is tried only where it fits the widths to this relative RMS, and puts the
#: path's nearest point at most this many times nearer than its farthest (a plane that
#: nearly contains the rays is ill-conditioned).
CONSTANT_RESIDUAL = 0.05
CONSTANT_DEPTH_RATIO = 2.0
#: Widths alone cannot tell a taper from a change of depth: a horn is also a pipe that
#: runs away from the camera. With no profile, the reading is kept only where it changes
#: the depths along the path by at most this factor: the widths then change by as
#: little, which a horn's taper does not do (on generated horns, 1.65 and more; on
#: pipes, 1.04-1.67). Beyond, the size-trend search decides. (Judging the two planes by
#: their sweeps' silhouettes there was tried and dropped: pipes in their true planes
#: were seen up to 0.04 IoU worse than in planes 40-60 degrees off, and with the focal
#: length estimated one horn's pipe reading was seen better, at 20% 3D error.)
CONSTANT_SURE_RATIO = 1.5
#: Where the tube starts at a fitted profile, a round tube's size is known, and the
#: constant-section reading must give the profile's own width at the start to within
#: this factor (its widths extrapolated there). That tells a horn, whose profile is
#: seen at one end of its taper, from a pipe: on generated ones the pipes' readings
#: gave 1.03-1.18 times the profile's width, the horns' 1.36-2.44 ...
CONSTANT_START_RATIO = 1.25
#: ... but where the reading changes the depths along the path by less than this factor,
#: the widths hardly change, and their slight slope fixes the plane ill: a mild taper
#: (a spout seen from its narrow end) then turns it tens of degrees. With a profile the
#: size-trend search, whose candidates contain the true plane, decides there instead.
#: (The generated pipes with a profile that the reading mended changed depths by
#: 1.44-1.81; two spouts, by 1.11 and 1.17, with their planes 24-34 degrees off.)
CONSTANT_PROFILE_MIN_RATIO = 1.25


def path_widths(path2: np.ndarray, mask: np.ndarray, k: Intrinsics) -> np.ndarray:
    """The mask's width across the image path ``path2`` (m, 2) at each of its points, as a
    sphere's at the image's centre would be seen; NaN off the mask."""
    m = len(path2)
    idx = np.arange(m)
    d2 = path2[np.minimum(idx + 2, m - 1)] - path2[np.maximum(idx - 2, 0)]
    d2 /= np.maximum(np.linalg.norm(d2, axis=1), 1e-12)[:, None]
    across = np.column_stack([-d2[:, 1], d2[:, 0]])
    neg, pos = mask_runs(mask, path2, across)
    q = k.ray(path2)
    # Off the image's centre a sphere is seen stretched along the radial direction, by
    # 1/cos of its angle off the optical axis: across the path, by this factor.
    return (pos - neg) / np.sqrt(1.0 + np.sum(across * q[:, :2], axis=1) ** 2)


def constant_section_plane(
    path2: np.ndarray, mask: np.ndarray, k: Intrinsics, basis: np.ndarray, start_width: float | None = None
) -> np.ndarray | None:
    """The normal, in the span of the rows of ``basis`` (j, 3), of the plane in which a
    tube of constant section along the image path ``path2`` (m, 2) has the mask's widths
    across the path; None where no such plane explains them (see the constants above).
    ``start_width``: the width (pixels) that the fitted profile at ``path2[0]`` is seen
    with; the reading must then agree with it (:data:`CONSTANT_START_RATIO`).

    On a plane ``n.X = d`` the depth of the point seen along the ray ``q = (u, v, 1)`` is
    ``d / (n.q)``, and a round section of radius ``r`` is seen ``2 f r (n.q) / d`` wide
    (the sphere the tube envelopes there, whatever the tube's turn towards the camera;
    off the image's centre it is stretched, and the widths are corrected for that).
    So a constant radius makes the width a linear function of ``q``, with the plane's
    normal as its coefficients: a least-squares fit, up to the scale that one view never
    gives. A pipe's widths fix the plane this way (its depths, not just its turn about one
    axis); the size trend of :func:`_size_roughness` forgives any linear change of size
    along the axis, and so accepts planes that make a pipe taper."""
    m = len(path2)
    if m < 8:
        return None
    q = k.ray(path2)
    w = path_widths(path2, mask, k)
    s = arc_length(path2)
    keep = np.isfinite(w) & (s >= CONSTANT_TRIM * s[-1]) & (s <= (1 - CONSTANT_TRIM) * s[-1])
    if keep.sum() < 8:
        return None
    a = q[keep] @ basis.T
    x = np.linalg.lstsq(a, w[keep], rcond=None)[0]
    r = np.abs(a @ x - w[keep])
    inner = r <= np.quantile(r, 1 - CONSTANT_DROP)
    x = np.linalg.lstsq(a[inner], w[keep][inner], rcond=None)[0]
    resid = float(np.sqrt(np.mean((a[inner] @ x - w[keep][inner]) ** 2)) / np.mean(w[keep]))
    n = x @ basis
    if np.linalg.norm(n) < 1e-12:
        return None
    n /= np.linalg.norm(n)
    inv_depth = q @ n
    if resid > CONSTANT_RESIDUAL or inv_depth.min() <= 0:
        return None
    if inv_depth.max() > CONSTANT_DEPTH_RATIO * inv_depth.min():
        return None
    if start_width is not None:
        seen = float((q[0] @ basis.T) @ x)
        if not start_width / CONSTANT_START_RATIO <= seen <= start_width * CONSTANT_START_RATIO:
            return None
    return n


def _width_basis(normals: list[np.ndarray], capped_start: bool) -> np.ndarray:
    """The normals a plane read from the widths may have: those of the candidates' plane
    (through the profile's axis) where the start is a fitted profile; any, without one
    (the candidates then turn about the facing lift's chord, a guess)."""
    if not capped_start:
        return np.eye(3)
    u = normals[0] / np.linalg.norm(normals[0])
    v = normals[1] - (normals[1] @ u) * u
    return np.array([u, v / np.linalg.norm(v)])


def lift_in_best_plane(
    path2,
    start,
    normals,
    union,
    k,
    size0,
    half,
    *,
    capped_start: bool = True,
    hold_end: bool = True,
    recentre: bool = True,
) -> tuple[SweptAxis, np.ndarray]:
    """The curved sweep in the plane through ``start`` that a round tube's widths give
    (:func:`constant_section_plane`), or else in whichever candidate plane gives the
    steadiest sizes (:func:`_size_roughness`), and that plane's normal; the first
    candidate when none lifts cleanly. ``recentre``: the chosen sweep's frames are then
    re-centred in that plane (:func:`recognition.modeling.sweep.recentred`).

    The widths' plane is taken where the start is a profile that agrees with it and the
    widths change enough to tell the plane (:data:`CONSTANT_PROFILE_MIN_RATIO`), and
    with no profile where it changes the depths little (:data:`CONSTANT_SURE_RATIO`).
    ``plane_search`` off (one candidate): the candidate."""
    if half is None and len(normals) > 1:
        constant = _constant_reading(path2, start, normals, union, k, size0, capped_start, hold_end, recentre)
        if constant is not None:
            return constant
    pts3, n = _steadiest_plane(path2, start, normals, union, k, size0, half, capped_start)
    return _finished(pts3, n, union, k, size0, half, hold_end, recentre), n


def _constant_reading(
    path2, start, normals, union, k, size0, capped_start: bool, hold_end: bool, recentre: bool
) -> tuple[SweptAxis, np.ndarray] | None:
    """The round sweep in the plane of :func:`constant_section_plane` through ``start``,
    and its normal (on the side of ``normals[0]``); None where there is none, or where
    its change of depth along the path says a taper may explain the widths as well
    (:data:`CONSTANT_SURE_RATIO`) or the widths change too little to tell the plane
    (:data:`CONSTANT_PROFILE_MIN_RATIO`)."""
    # A profile is seen as wide as the sphere of its radius at its centre.
    start_width = 2.0 * k.f * size0 / float(start[2]) if capped_start else None
    n = constant_section_plane(path2, union, k, _width_basis(normals, capped_start), start_width)
    if n is None:
        return None
    ratio = _depth_ratio(path2, k, n)
    if (ratio < CONSTANT_PROFILE_MIN_RATIO) if capped_start else (ratio > CONSTANT_SURE_RATIO):
        return None
    pts3 = lift(path2, start, n, k)
    if pts3 is None:
        return None
    n = n if n @ normals[0] >= 0 else -n
    try:
        return _finished(pts3, n, union, k, size0, None, hold_end, recentre), n
    except BadInputError:
        return None


def _finished(pts3, n, union, k, size0, half, hold_end: bool, recentre: bool) -> SweptAxis:
    """The sweep along the lifted axis ``pts3`` in the plane with normal ``n``, its end
    held (``hold_end``) and its frames re-centred (``recentre``) where that bends it no
    tighter."""
    plain = sweep_axis(pts3, union, k, ref=n, size0=size0, half=half, hold_end=hold_end, inscribed_end=hold_end)
    if not recentre:
        return plain
    moved = sweep_axis(
        pts3, union, k, ref=n, size0=size0, half=half, hold_end=hold_end, inscribed_end=hold_end, recentre=n
    )
    # Re-centred frames can bend the axis tighter than its sections are wide, and such a
    # sweep is smoothed or thinned later at a cost to the whole part: keep it only where
    # it bends no tighter than before (or stays clear of its sections).
    scale = max(half) if half else 1.0
    if bend_ratio(moved, scale) <= max(bend_ratio(plain, scale), RECENTRE_BEND_OK):
        return moved
    return plain


def _depth_ratio(path2: np.ndarray, k: Intrinsics, n: np.ndarray) -> float:
    """How many times nearer than its farthest point the plane with normal ``n`` puts the
    nearest point of the image path ``path2``."""
    inv_depth = np.abs(k.ray(path2) @ n)
    return float(inv_depth.max() / max(float(inv_depth.min()), 1e-12))


def _steadiest_plane(path2, start, normals, union, k, size0, half, capped_start: bool) -> tuple[np.ndarray, np.ndarray]:
    """The lifted axis (p, 3) and normal of the candidate plane whose sweep has the
    steadiest sizes (:func:`_size_roughness`); the first candidate when none lifts."""
    best, best_score = None, math.inf
    for n in normals:
        pts3 = lift(path2, start, n, k)
        if pts3 is None:
            continue
        try:
            trial = sweep_axis(pts3, union, k, ref=n, size0=size0, half=half, hold_end=False)
        except BadInputError:
            continue
        score = _size_roughness(trial, capped_start)
        if score < best_score:
            best, best_score = (pts3, n), score
    if best is None:
        pts3 = onto_plane(path2, start, normals[0], k)
        pts3[0] = start
        best = (pts3, normals[0])
    return best


#: A sweep whose sections reach at most this share of the axis's bend radius is clear
#: of itself however its re-centring changed the bend.
RECENTRE_BEND_OK = 0.5


def bend_ratio(swept: SweptAxis, scale: float = 1.0) -> float:
    """The largest section half-size over the local bend radius along the axis (a sweep
    folds onto itself from 1)."""
    c = swept.centres
    if len(c) < 3:
        return 0.0
    a, b = c[1:-1] - c[:-2], c[2:] - c[1:-1]
    la, lb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    cosang = np.clip(np.sum(a * b, axis=1) / np.maximum(la * lb, 1e-300), -1.0, 1.0)
    # Curvature from the turn over the mean step: angle / step.
    curv = np.arccos(cosang) / np.maximum(0.5 * (la + lb), 1e-300)
    return float(np.max(curv * swept.sizes[1:-1] * scale))
