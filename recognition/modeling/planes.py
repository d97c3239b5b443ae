"""Lifting an image path onto a 3D plane: the planes tried about a profile's axis, the
ray-plane lift, and the choice of the plane whose sweep has the steadiest sizes.
"""

from __future__ import annotations

import math

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics
from recognition.modeling.sweep import SweptAxis, sweep_axis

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
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    keep = s <= (1 - PLANE_TREND_END) * s[-1]
    if not capped_start:
        keep &= s >= PLANE_TREND_END * s[-1]
    if keep.sum() < 4:
        return math.inf
    sizes = swept.sizes[keep]
    fit = np.polyval(np.polyfit(s[keep], sizes, 1), s[keep])
    return float(np.sqrt(np.mean((sizes - fit) ** 2)) / max(float(np.mean(sizes)), 1e-12))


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
    """The curved sweep in whichever candidate plane through ``start`` gives the
    steadiest sizes (:func:`_size_roughness`), and that plane's normal; the first
    candidate when none lifts cleanly. ``recentre``: the chosen sweep's frames are then
    re-centred in that plane (:func:`recognition.modeling.sweep.recentred`)."""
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
    pts3, n = best
    plain = sweep_axis(pts3, union, k, ref=n, size0=size0, half=half, hold_end=hold_end, inscribed_end=hold_end)
    if not recentre:
        return plain, n
    moved = sweep_axis(
        pts3, union, k, ref=n, size0=size0, half=half, hold_end=hold_end, inscribed_end=hold_end, recentre=n
    )
    # Re-centred frames can bend the axis tighter than its sections are wide, and such a
    # sweep is smoothed or thinned later at a cost to the whole part: keep it only where
    # it bends no tighter than before (or stays clear of its sections).
    scale = max(half) if half else 1.0
    if bend_ratio(moved, scale) <= max(bend_ratio(plain, scale), RECENTRE_BEND_OK):
        return moved, n
    return plain, n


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
