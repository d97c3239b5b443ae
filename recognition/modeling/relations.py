"""Part relations (beyond the paper; its §8 leaves them for future work): which fitted
parts share an axis, and what that fixes that the per-part fits cannot.

The paper fits every part on its own. One view leaves each profile's depth free (a circle
of radius r at depth z looks like one of 2r at 2z), so stacked parts come out at
unrelated scales, and placing them by where their masks touch
(:func:`recognition.modeling.assembly.place_by_contact`) goes wrong wherever a part is
hidden: a lamp's stem disappears under its shade, the shade is placed at the depth of the
stem's *visible* end, and the whole shade floats in front of the stem. Two straight parts
whose 3D axes are parallel and whose projected axes lie on one image line are instead
taken as coaxial: the one scale about the camera centre that puts one axis on the other's
line is exact, whatever hides the contact, and a stem that ends short of the coaxial part
above it, behind that part's mask, is carried on to meet it.

Legs are the other relation one view gets wrong part by part (:func:`legs_relations`).
Each leg is lifted from its own image line, so a table's legs, parallel in truth, come
out a few degrees apart, and their feet, placed one by one, end at slightly different
heights. Straight legs of one parent within :data:`PARALLEL_DEG` of their mean are
turned to it, each about its midpoint (the turn that moves its image least); those whose
feet then lie within :data:`FLOOR_SHARE` of one plane across that direction are carried
on or cut back along their axes to the least-squares plane. Both are recorded
(``parallel``, ``same_floor``) and the floor's normal becomes the world's up
(:func:`recognition.modeling.assembly.to_graph`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.graph.transform import rotation_between
from recognition.modeling.fitted import Fitted
from recognition.modeling.profile_fit import Rect3D
from recognition.modeling.sweep import SweptAxis

__all__ = [
    "COAXIAL_DEG",
    "FLOOR_SHARE",
    "PARALLEL_DEG",
    "Coaxial",
    "Legs",
    "coaxial_clusters",
    "coaxial_pair",
    "legs_relations",
    "reach_hidden",
    "root_of",
    "snap_coaxial",
]

#: Two straight parts are coaxial where their 3D axes are within this angle ...
COAXIAL_DEG = 12.0
#: ... and both ends of each projected axis lie within this share of the part's projected
#: radius (at least 1.5 px) of the other's projected axis line.
COAXIAL_SHARE = 0.25
#: The coaxial scale is trusted only this near the scale the contact gives (a factor):
#: beyond it the parts are parallel neighbours, not a stack.
COAXIAL_SCALE_RANGE = 2.0
#: A gap along the common axis is carried over only if this share of its projected
#: samples lies in the mask of the part it runs into (hidden behind it) ...
HIDDEN_SHARE = 0.8
#: ... and it is at most this many times the stem's visible length.
HIDDEN_MAX = 10.0


@dataclass(frozen=True)
class Coaxial:
    """``moved`` (of the group being placed) shares its axis with ``fixed`` (of a placed
    group); ``scale`` about the camera centre puts ``moved`` on ``fixed``'s axis line."""

    moved: str
    fixed: str
    scale: float


def _axis(f: Fitted) -> tuple[np.ndarray, np.ndarray]:
    c = f.swept.centres
    d = c[-1] - c[0]
    return c[0], d / max(float(np.linalg.norm(d)), 1e-12)


def _radius(f: Fitted) -> float:
    """The part's median section radius (camera units)."""
    r = float(np.median(f.swept.sizes))
    if isinstance(f.profile, Rect3D):
        r *= 0.5 * max(f.profile.width, f.profile.height)
    return r


def _line_distance_px(k: Intrinsics, pts: np.ndarray, line: Fitted) -> np.ndarray:
    """Image distances of 3D points ``pts`` from the projected axis line of ``line``."""
    ends = k.project(line.swept.centres[[0, -1]])
    d = ends[1] - ends[0]
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return np.full(len(pts), np.inf)
    normal = np.array([-d[1], d[0]]) / n
    return np.abs((k.project(pts) - ends[0]) @ normal)


def _image_radius_px(k: Intrinsics, f: Fitted) -> float:
    z = float(np.median(f.swept.centres[:, 2]))
    return k.f * _radius(f) / max(z, 1e-12)


def _on_line(k: Intrinsics, a: Fitted, b: Fitted) -> bool:
    ends = a.swept.centres[[0, -1]]
    return bool(np.all(_line_distance_px(k, ends, b) <= max(1.5, COAXIAL_SHARE * _image_radius_px(k, a))))


def coaxial_pair(
    fitted: dict[str, Fitted], moving: list[str], placed: list[str], k: Intrinsics, contact_scale: float
) -> Coaxial | None:
    """The coaxial pair (straight parts, one of each group) that places the group
    ``moving`` on ``placed``: the pair whose axes are most nearly parallel, with its
    scale, or None where no pair qualifies."""
    best: tuple[float, Coaxial] | None = None
    for m in moving:
        a = fitted[m]
        if not a.straight:
            continue
        _, da = _axis(a)
        for p in placed:
            b = fitted[p]
            if not b.straight:
                continue
            p0, db = _axis(b)
            angle = math.degrees(math.acos(min(1.0, abs(float(da @ db)))))
            if angle > COAXIAL_DEG or not (_on_line(k, a, b) and _on_line(k, b, a)):
                continue
            # The scale s that puts s * (a's axis points) nearest b's axis line: with P
            # the projection across b's direction, minimize sum |P (s c - p0)|^2.
            proj = np.eye(3) - np.outer(db, db)
            pc = a.swept.centres[[0, -1]] @ proj
            denom = float(np.sum(pc * pc))
            if denom < 1e-18:
                continue
            s = float(np.sum(pc @ (proj @ p0))) / denom
            if not (contact_scale / COAXIAL_SCALE_RANGE <= s <= contact_scale * COAXIAL_SCALE_RANGE):
                continue
            if best is None or angle < best[0]:
                best = (angle, Coaxial(m, p, s))
    return None if best is None else best[1]


def _extended(f: Fitted, end: np.ndarray) -> Fitted:
    """The straight part ``f`` with its last frame moved to ``end`` (on its axis line),
    frames re-spaced and the last size carried on."""
    sw = f.swept
    m = len(sw.centres)
    t = np.linspace(0.0, 1.0, m)
    centres = sw.centres[0] + np.outer(t, end - sw.centres[0])
    old = float(np.linalg.norm(sw.centres[-1] - sw.centres[0]))
    new = float(np.linalg.norm(end - sw.centres[0]))
    # Old frames keep their sizes at their arc length; the new stretch keeps the last.
    sizes = np.interp(t * new, np.linspace(0.0, old, m), sw.sizes)
    return replace(f, swept=SweptAxis(centres, np.repeat(sw.tangents[-1:], m, axis=0), sizes))


def reach_hidden(fitted: dict[str, Fitted], stems: list[str], into: str, mask: np.ndarray, k: Intrinsics) -> str | None:
    """Carry a profile-less straight part of ``stems`` (a stem on its parent's axis) on
    along its axis to the near end of the coaxial part ``into``, where the gap between
    them lies behind ``into``'s mask (in place). Returns the stem carried on, if any."""
    top = fitted[into]
    h, w = mask.shape
    for name in stems:
        f = fitted[name]
        if f.parent is None or f.profile is not None or not f.straight:
            continue
        start, d = _axis(f)
        end = f.swept.centres[-1]
        length = float(np.linalg.norm(end - start))
        if not _on_line(k, top, f):
            continue
        # The near end of ``into`` along the stem's axis, beyond the stem's end.
        along = (top.swept.centres[[0, -1]] - start) @ d
        target = float(along.min())
        if target <= length or target > (1.0 + HIDDEN_MAX) * length:
            continue
        gap = start + np.outer(np.linspace(length, target, 24)[1:-1], d)
        px = k.project(gap)
        xi, yi = np.floor(px[:, 0]).astype(int), np.floor(px[:, 1]).astype(int)
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        if not ok.all() or mask[yi, xi].mean() < HIDDEN_SHARE:
            continue
        fitted[name] = _extended(f, start + target * d)
        return name
    return None


#: A leg counts as on its parent's axis (and joins its parent's coaxial cluster) within
#: this angle, its ends within COAXIAL_SHARE of its radius from the parent's axis line.
ON_AXIS_DEG = 1.0


def root_of(fitted: dict[str, Fitted], n: str) -> str:
    """The part at the top of ``n``'s parent chain (the root of its rigid group)."""
    while (parent := fitted[n].parent) is not None and parent in fitted:
        n = parent
    return n


def coaxial_clusters(fitted: dict[str, Fitted], pairs: list[Coaxial], k: Intrinsics) -> list[list[str]]:
    """Sets of parts on one axis: the pairs placement used, joined with the straight legs
    that carry on their parent's axis (a lamp's stem); each set in fitting order."""
    link: dict[str, str] = {n: n for n in fitted}

    def find(n: str) -> str:
        while link[n] != n:
            link[n] = link[link[n]]
            n = link[n]
        return n

    def join(a: str, b: str) -> None:
        link[find(a)] = find(b)

    for p in pairs:
        if p.moved in fitted and p.fixed in fitted:
            join(p.moved, p.fixed)
    for n, f in fitted.items():
        if f.parent is None or f.parent not in fitted:
            continue
        parent = fitted[f.parent]
        if not (f.straight and parent.straight):
            continue
        angle = math.degrees(math.acos(min(1.0, abs(float(_axis(f)[1] @ _axis(parent)[1])))))
        if angle <= ON_AXIS_DEG and _on_line(k, f, parent):
            join(n, f.parent)
    sets: dict[str, list[str]] = {}
    for n in fitted:
        sets.setdefault(find(n), []).append(n)
    return [members for members in sets.values() if len(members) >= 2]


def _moved(f: Fitted, rot: np.ndarray, about: np.ndarray, shift: np.ndarray) -> Fitted:
    """``f`` turned by ``rot`` about the point ``about``, then shifted (camera frame)."""
    from recognition.modeling.profile_fit import Circle3D

    def point(p: np.ndarray) -> np.ndarray:
        return (p - about) @ rot.T + about + shift

    sw = f.swept
    swept = SweptAxis(point(sw.centres), sw.tangents @ rot.T, sw.sizes)
    prof = f.profile
    if isinstance(prof, Circle3D):
        prof = Circle3D(point(prof.centre), rot @ prof.normal, prof.radius)
    elif isinstance(prof, Rect3D):
        prof = Rect3D(point(prof.centre), rot @ prof.u, rot @ prof.v, prof.width, prof.height)
    return replace(f, swept=swept, profile=prof, ref=rot @ f.ref)


def snap_coaxial(fitted: dict[str, Fitted], cluster: list[str]) -> None:
    """Put the cluster's parts exactly on one line (in place): the line the groups' own
    axes agree on, each weighted by its length (a long part's axis direction is the
    better determined: a thin base's profile normal can be 10 degrees off). A group's
    axis is its longest member fitted from its own profile: a stem only carries its
    parent's direction on and is no evidence of its own. Each group (a root and what
    hangs from it) turns and shifts rigidly."""
    roots = sorted({root_of(fitted, n) for n in cluster}, key=list(fitted).index)
    axes = {}
    for r in roots:
        members = [n for n in cluster if root_of(fitted, n) == r]
        own = [n for n in members if fitted[n].profile is not None] or members
        axes[r] = max(own, key=lambda n: _length(fitted[n]))
    ref_dir = _axis(fitted[axes[roots[0]]])[1]
    dirs, mids, weights = [], [], []
    for r in roots:
        f = fitted[axes[r]]
        _, d = _axis(f)
        dirs.append(d if d @ ref_dir >= 0 else -d)
        mids.append(f.swept.centres.mean(axis=0))
        weights.append(_length(f))
    w = np.asarray(weights) / max(sum(weights), 1e-12)
    common = (w[:, None] * np.asarray(dirs)).sum(axis=0)
    common /= np.linalg.norm(common)
    point = (w[:, None] * np.asarray(mids)).sum(axis=0)
    for r, d, mid in zip(roots, dirs, mids):
        rot = rotation_between(d, common)
        off = mid - point
        shift = (point + (off @ common) * common) - mid
        for n in [m for m in fitted if root_of(fitted, m) == r]:
            fitted[n] = _moved(fitted[n], rot, mid, shift)


def _length(f: Fitted) -> float:
    return float(np.linalg.norm(f.swept.centres[-1] - f.swept.centres[0]))


#: Straight legs of one parent are taken as parallel where each 3D axis is within this
#: angle (degrees) of their length-weighted mean. Lifted each from its own image line, a
#: table's legs come out up to 2.7 degrees off their mean on the generated tables (seeds
#: 0-7); legs that splay on purpose are farther apart than this.
PARALLEL_DEG = 6.0
#: Parallel legs stand on one floor where each foot lies within this share of their
#: median length of the median foot, measured along their common direction. On the
#: generated tables (seeds 0-7) they lie within 4.8%: the feet are levelled across the
#: parent's axis (:func:`recognition.modeling.attachments.legs_on_common_ground`), which
#: is up to 4 degrees off the legs' mean; a leg meant to be shorter is farther off.
FLOOR_SHARE = 0.08
#: A foot is moved onto the floor only if that leaves the leg at least this share of its
#: length (a floor behind the leg's top would turn it round).
FLOOR_MIN_LENGTH = 0.5


@dataclass(frozen=True)
class Legs:
    """Straight legs of one parent (bodies, in fitting order) made ``parallel``, and
    those of them whose feet were put on one ``floor``; ``down`` : (3,) their common
    direction (camera frame), from the parent to the feet."""

    parallel: tuple[str, ...]
    floor: tuple[str, ...]
    down: np.ndarray


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


def _mean_direction(fitted: dict[str, Fitted], names: list[str], sense: np.ndarray) -> np.ndarray:
    """The length-weighted mean of the parts' axis directions, each turned to ``sense``
    (a long leg's direction is the better determined)."""
    total = np.zeros(3)
    for n in names:
        d = _axis(fitted[n])[1]
        total += _length(fitted[n]) * (d if d @ sense >= 0 else -d)
    return total / max(float(np.linalg.norm(total)), 1e-12)


def _parallel_sets(fitted: dict[str, Fitted], stacked: set[str]) -> list[tuple[list[str], np.ndarray]]:
    """Per parent and per side of it, the straight legs within PARALLEL_DEG of their
    mean (the farthest dropped until the rest agree), with that mean."""
    legs: dict[str, list[str]] = {}
    for n, f in fitted.items():
        if f.parent is not None and f.parent in fitted and f.straight and n not in stacked:
            legs.setdefault(f.parent, []).append(n)
    out = []
    for parent, names in legs.items():
        a = _axis(fitted[parent])[1]
        for sense in (a, -a):
            same = [n for n in names if float(_axis(fitted[n])[1] @ sense) > 0]
            while len(same) >= 2:
                mean = _mean_direction(fitted, same, sense)
                worst = max(same, key=lambda n: _angle_deg(_axis(fitted[n])[1], mean))
                if _angle_deg(_axis(fitted[worst])[1], mean) <= PARALLEL_DEG:
                    out.append((same, mean))
                    break
                same.remove(worst)
    return out


def legs_relations(fitted: dict[str, Fitted], clusters: list[list[str]]) -> list[Legs]:
    """Make parallel legs parallel and put their feet on one floor (in place); returns
    what was done, per set of legs. A leg runs from the end it hangs from (its first
    frame, on its parent) to its foot (its last), which alone moves to meet the floor;
    parts on a coaxial cluster (a lamp's stem) are no legs."""
    stacked = {n for c in clusters for n in c}
    out = []
    for names, down in _parallel_sets(fitted, stacked):
        for n in names:  # each runs along ``down`` already, within PARALLEL_DEG
            # About its midpoint: the turn that moves its image least (about its top end,
            # the generated tables' silhouette IoU fell 0.962 -> 0.940, about the middle
            # to 0.956); its top slides along the parent's face, to first order.
            f = fitted[n]
            fitted[n] = _moved(f, rotation_between(_axis(f)[1], down), f.swept.centres.mean(axis=0), np.zeros(3))
        # The floor: the least-squares plane across ``down`` through the feet that agree.
        heights = {n: float(fitted[n].swept.centres[-1] @ down) for n in names}
        reach = FLOOR_SHARE * float(np.median([_length(fitted[n]) for n in names]))
        middle = float(np.median(list(heights.values())))
        near = [n for n in names if abs(heights[n] - middle) <= reach]
        floor = float(np.mean([heights[n] for n in near])) if near else middle
        length = {n: floor - float(fitted[n].swept.centres[0] @ down) for n in near}
        on_floor = tuple(n for n in near if length[n] >= FLOOR_MIN_LENGTH * _length(fitted[n]))
        if len(on_floor) < 2:
            on_floor = ()
        for n in on_floor:
            fitted[n] = _extended(fitted[n], fitted[n].swept.centres[0] + length[n] * down)
        out.append(Legs(tuple(names), on_floor, down))
    return out
