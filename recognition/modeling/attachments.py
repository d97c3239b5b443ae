"""Profile-less parts that hang from a fitted parent (paper §5.4, last paragraph): handles
lifted onto the parent's axis plane, legs standing on its end face, bodies that carry
its axis on, and the label gaps that say which parent a part touches.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from autosweep_cad.graph import (
    PartKind,
)
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance
from recognition.modeling import axis as axis_mod
from recognition.modeling.axis import pixel_axes
from recognition.modeling.fitted import FIT_FAILURES, Fitted
from recognition.modeling.options import ModelingOptions
from recognition.modeling.planes import PLANE_GRAZE_DEG, image_step, onto_plane, path_widths
from recognition.modeling.profile_fit import (
    Rect3D,
)
from recognition.modeling.sweep import SweptAxis, mask_run, section_points, sweep_axis

#: A part touches its parent when one of its ends is within this share of the parent's
#: radius beyond the surface.
BRIDGE_SLACK = 0.1
#: A part that touches nowhere (a network's handle mask often misses the thin arms where
#: it joins) has each end within this many radii of the parent's axis carried in ...
BRIDGE_REACH = 2.0
#: ... to this share of the parent's radius, inside the wall, as a drawn handle's end is.
BRIDGE_INSET = 0.9


def _radius_at(parent: Fitted, t: float) -> float:
    """A cylinder parent's radius (camera-frame units) at ``t`` of its axis length."""
    c = parent.swept.centres
    along = axis_mod.arc_length(c)
    return float(np.interp(t * along[-1], along, parent.swept.sizes))


def _end_offsets(parent: Fitted, centres: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """For the first and the last of ``centres``: the foot on the parent's axis, the unit
    direction out from it, the distance and the parent's radius there."""
    p0, p1 = parent.swept.centres[0], parent.swept.centres[-1]
    length = float(np.linalg.norm(p1 - p0))
    a = (p1 - p0) / length
    out = []
    for e in (centres[0], centres[-1]):
        t = float(np.clip((e - p0) @ a, 0.0, length))
        foot = p0 + a * t
        d = float(np.linalg.norm(e - foot))
        out.append((foot, (e - foot) / max(d, 1e-12), d, _radius_at(parent, t / length)))
    return out


def bridged_to(parent: Fitted, swept: SweptAxis) -> SweptAxis:
    """A profile-less part that touches its parent nowhere, with each end near the parent
    that heads towards it carried on, straight and at the end's size, into the parent's
    wall (paper §5.4: a handle starts from its contact with the built body). A part that
    touches (a spout leaving a kettle, a handle whose arms were seen), an end that heads
    away (a teapot's spout ends within reach of the axis, and a bridge back from there
    would fold the sweep on itself) and parents that are not round are left as they are."""
    if (
        parent.kind is not PartKind.CYLINDER
        or np.linalg.norm(parent.swept.centres[-1] - parent.swept.centres[0]) < 1e-12
    ):
        return swept
    ends = _end_offsets(parent, swept.centres)
    if any(d <= r * (1 + BRIDGE_SLACK) for _, _, d, r in ends):
        return swept
    centres, tangents, sizes = swept.centres, swept.tangents, swept.sizes
    step = float(np.median(np.linalg.norm(np.diff(centres, axis=0), axis=1))) or 1.0
    for end, (foot, away, dist, r) in zip((0, -1), ends):
        if dist > BRIDGE_REACH * r:
            continue
        e = centres[end]
        target = foot + away * r * BRIDGE_INSET
        # Carried on only: a bridge that turns back on the part (a spout's open end,
        # within reach of the axis, heads away from it) would fold the sweep on itself.
        outward = tangents[end] if end == -1 else -tangents[0]
        if float((target - e) @ outward) <= 0:
            continue
        n = max(2, int(np.ceil(float(np.linalg.norm(e - target)) / step)))
        bridge = np.linspace(target, e, n + 1)[:-1] if end == 0 else np.linspace(e, target, n + 1)[1:]
        d = (e - target) if end == 0 else (target - e)
        tan = np.tile(d / np.linalg.norm(d), (n, 1))
        size = np.full(n, sizes[end])
        if end == 0:
            centres, tangents, sizes = (
                np.vstack([bridge, centres]),
                np.vstack([tan, tangents]),
                np.concatenate([size, sizes]),
            )
        else:
            centres, tangents, sizes = (
                np.vstack([centres, bridge]),
                np.vstack([tangents, tan]),
                np.concatenate([sizes, size]),
            )
    return SweptAxis(centres, tangents, sizes)


#: A handle is seen in front of its parent when this share of its mask lies inside the
#: parent's outline (its convex hull): it hides part of the parent.
FRONT_SHARE = 0.15
#: Turns (degrees) of the plane through the parent's axis tried for a handle in front.
HANDLE_TURNS_DEG = tuple(range(0, 85, 5))
#: Turns (degrees, both ways) tried for a handle beside or behind its parent.
SIDE_TURNS_DEG = tuple(range(-80, 81, 2))
#: How far a handle's visible arc, lifted onto its true plane, strays from mirror symmetry
#: about the height of its outermost point (:func:`apex_asymmetry`): the RMS on the
#: generated mugs of seeds 0-39 whose handle is beside or behind the body (0.052).
APEX_ASYMMETRY_SD = 0.05
#: How far (degrees) a handle beside or behind its body is turned from the camera-facing
#: plane: the RMS on those same mugs (24.7). The prior that keeps a weakly seen arc (low
#: elevation, a short visible piece) near the facing plane.
SIDE_TURN_SD_DEG = 25.0
#: A handle hangs within its body's height: a plane that lifts part of the arc more than
#: this share of the body's radius past the axis's ends is not taken while another keeps
#: it within (a handle behind a mug seen from above shows its top arm over the far rim;
#: in the facing plane that arm rises above the mug). Before that, a plane must put the
#: arc's nearer end within :data:`BRIDGE_REACH` radii of the axis, where it can be
#: carried into the wall, or else as near as any plane can.
WITHIN_HEIGHT_SLACK = 0.1


def _inside_share(body: Instance, parent: Fitted) -> float:
    """The share of ``body``'s mask inside the convex hull of its parent's."""
    import cv2

    ys, xs = np.nonzero(parent.body.mask)
    if len(xs) < 3 or not body.mask.any():
        return 0.0
    hull = cv2.convexHull(np.column_stack([xs, ys]).astype(np.int32))
    inside = np.zeros(body.mask.shape, np.uint8)
    cv2.fillConvexPoly(inside, hull, 1)
    return float((inside.astype(bool) & body.mask).sum()) / float(body.mask.sum())


def _in_front(body: Instance, parent: Fitted) -> bool:
    return _inside_share(body, parent) >= FRONT_SHARE


def apex_asymmetry(pts3: np.ndarray, origin: np.ndarray, a: np.ndarray) -> float:
    """How far the outermost point of a lifted handle ``pts3`` (n, 3) lies from halfway
    between its two arms, along the axis ``a`` through ``origin``, over the arms' span.

    The arms are compared where both reach the same distance from the axis (the farther
    of the two visible ends), so a body that hides more of one arm than of the other
    does not count. A handle's arc is near mirror-symmetric about its outermost point's
    height (0); lifted onto a plane turned off the true one, the view's elevation shears
    it along the axis (the outermost point climbs or drops against the arms). An arc whose
    outermost point is one of its ends has no apex: +-0.5."""
    rel = pts3 - origin
    z = rel @ a
    rad = np.linalg.norm(rel - np.outer(z, a), axis=1)
    i = int(np.argmax(rad))
    if i in (0, len(rad) - 1):
        return 0.5 if i == 0 else -0.5
    level = max(rad[0], rad[-1])

    def height_at(r: np.ndarray, h: np.ndarray) -> float:
        """Where the arm ``r``, ``h`` (from its end to the apex) first reaches ``level``."""
        j = int(np.argmax(r >= level))
        if j == 0:
            return float(h[0])
        f = (level - r[j - 1]) / max(r[j] - r[j - 1], 1e-12)
        return float(h[j - 1] + f * (h[j] - h[j - 1]))

    z0, z1 = height_at(rad[: i + 1], z[: i + 1]), height_at(rad[i:][::-1], z[i:][::-1])
    return float(np.clip((z[i] - 0.5 * (z0 + z1)) / max(abs(z1 - z0), 1e-12), -0.5, 0.5))


def _axis_frame(parent: Fitted) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A round parent's unit axis, and the unit normals (square to it) of the plane
    through it that faces the camera and of the plane a quarter turn from that one; None
    for a parent that is not round or has no length."""
    pc = parent.swept.centres
    a = pc[-1] - pc[0]
    if parent.kind is not PartKind.CYLINDER or np.linalg.norm(a) < 1e-12:
        return None
    a = a / np.linalg.norm(a)
    ref = parent.ref - (parent.ref @ a) * a
    if np.linalg.norm(ref) < 1e-12:
        return None
    ref = ref / np.linalg.norm(ref)
    return a, ref, np.cross(a, ref)


def _turned(ref: np.ndarray, side: np.ndarray, deg: float) -> np.ndarray:
    t = math.radians(deg)
    return math.cos(t) * ref + math.sin(t) * side


def handle_plane(body: Instance, parent: Fitted, path2: np.ndarray, k: Intrinsics) -> np.ndarray:
    """The normal of the plane through the parent's axis that the handle lies in (the
    parent's symmetry: a handle of a round body lies in a plane through its axis).

    One seen in front hides part of its parent, and its ends, where it meets the parent,
    are seen inside the parent's outline: in the facing plane they would lift to points
    inside the parent. The plane is turned about the axis, towards the camera, until both
    ends lift onto the parent's surface (paper §5.4: a profile-less part starts from its
    contact with the built body).

    Beside or behind its parent a handle's ends are hidden where it meets the parent, and
    what is seen of it is an arc that leaves the parent's outline and comes back. Its
    silhouette then gives the plane: the view's elevation shears an arc lifted onto a
    wrong plane along the axis (:func:`apex_asymmetry`), and the plane chosen is the
    likeliest of that asymmetry and of the turn from the facing plane
    (:data:`APEX_ASYMMETRY_SD`, :data:`SIDE_TURN_SD_DEG`)."""
    pc = parent.swept.centres
    frame = _axis_frame(parent)
    if frame is None:
        return parent.ref
    a, ref, side = frame
    rays = k.ray(path2)
    ray_len = np.linalg.norm(rays, axis=1)
    front = _in_front(body, parent)
    turns = [s * d for d in HANDLE_TURNS_DEG for s in ((1.0, -1.0) if d else (1.0,))] if front else SIDE_TURNS_DEG
    length = float(np.linalg.norm(pc[-1] - pc[0]))
    slack = WITHIN_HEIGHT_SLACK * float(np.max(parent.swept.sizes))
    # (radii beyond reach, past the body's ends, cost): attached first, then within the
    # body's height, then the likeliest.
    best, best_key = parent.ref, (math.inf, True, math.inf)
    for deg in turns:
        n = _turned(ref, side, deg)
        if np.any(np.abs(rays @ n) < 1e-3 * ray_len):
            continue
        pts3 = onto_plane(path2, pc[0], n, k)
        if np.any(pts3[:, 2] <= 0):
            continue
        ends = _end_offsets(parent, pts3)
        if front:
            if deg and pts3[len(pts3) // 2][2] >= ends[0][0][2]:
                continue  # this turn puts the handle behind its parent
            cost = sum(((d - r) / max(r, 1e-12)) ** 2 for _, _, d, r in ends)
        else:
            cost = (apex_asymmetry(pts3, pc[0], a) / APEX_ASYMMETRY_SD) ** 2 + (deg / SIDE_TURN_SD_DEG) ** 2
        along = (pts3 - pc[0]) @ a
        reach = min(d / max(r, 1e-12) for _, _, d, r in ends)
        key = (max(0.0, reach - BRIDGE_REACH), bool(along.min() < -slack or along.max() > length + slack), cost)
        if key < best_key:
            best, best_key = n, key
    return best


#: Turns (degrees) of the plane through the parent's axis in which a part is checked for
#: leaving its parent (:func:`leaves_parent`).
LEAVE_TURNS_DEG = tuple(range(-80, 81, 10))
#: The tapered-tube reading of a spout's widths (:func:`tapered_plane`): the turns tried
#: (degrees) ...
TAPER_TURNS_DEG = tuple(range(-85, 86))
#: ... the points its image path is resampled to, where the mask's width is read ...
TAPER_SAMPLES = 160
#: ... the share of the path left out at each end (the parent's rim, the open end) ...
TAPER_TRIM = 0.05
#: ... the range of the section's change along the path (end over start, less one) that
#: a plane may give it (a spout narrows towards its end; the generated ones to 0.5-0.9
#: of their start) ...
TAPER_RANGE = (-0.6, 0.1)
#: ... and the relative RMS of the widths' fit beyond which the reading is not trusted
#: (on generated taps, 0.015-0.042 where it held; 0.2 and more on torn masks).
TAPER_RESIDUAL = 0.06


def leaves_parent(parent: Fitted, path2: np.ndarray, k: Intrinsics) -> bool:
    """Whether the profile-less part along ``path2`` leaves its parent (a kettle's or a
    tap's spout) rather than hanging from it in an arc (a mug's handle): in every plane
    through the parent's axis that lifts it, its far end lies more than
    :data:`BRIDGE_REACH` radii from the axis, where a handle comes back to the body (on
    generated mugs, at most 1.3 radii in the nearest plane; taps' spouts, 2.6 and more).
    Such a part has no arc whose symmetry :func:`apex_asymmetry` could read. (Asking also
    that its outermost point be one of its ends was tried and dropped: a spout that bends
    down past its outermost point, or a wrong plane's lift, gives it an apex.)"""
    frame = _axis_frame(parent)
    if frame is None:
        return False
    _, ref, side = frame
    origin = parent.swept.centres[0]
    lifted = 0
    for deg in LEAVE_TURNS_DEG:
        n = _turned(ref, side, deg)
        pts3 = onto_plane(path2, origin, n, k)
        if np.any(pts3[:, 2] <= 0) or not np.all(np.isfinite(pts3)):
            continue
        lifted += 1
        far = max(d / max(r, 1e-12) for _, _, d, r in _end_offsets(parent, pts3))
        if far <= BRIDGE_REACH:
            return False
    return lifted > 0


def tapered_plane(parent: Fitted, path2: np.ndarray, mask: np.ndarray, k: Intrinsics) -> np.ndarray | None:
    """The normal of the plane through the parent's axis in which a round tube whose
    radius changes linearly along its length has the mask's widths across ``path2``;
    None where no turn explains them (:data:`TAPER_RESIDUAL`, :data:`TAPER_RANGE`).

    A round section of radius ``r`` at the point seen along the ray ``q`` of the plane
    ``n.X = d`` is seen ``2 f r (n.q) / d`` wide (see
    :func:`recognition.modeling.planes.constant_section_plane`, whose constant radius a
    spout's taper breaks). With ``r = r0 (1 + c u)``, ``u`` the share of the 3D length
    that the plane gives the path, the widths are linear in ``(n.q, u n.q)``: for each
    turn a least-squares fit, and the turn that fits best is taken."""
    frame = _axis_frame(parent)
    if frame is None or len(path2) < 4:
        return None
    _, ref, side = frame
    path2 = axis_mod.resample(path2, TAPER_SAMPLES)
    w, q = path_widths(path2, mask, k), k.ray(path2)
    s = axis_mod.arc_length(path2)
    keep = np.isfinite(w) & (s >= TAPER_TRIM * s[-1]) & (s <= (1 - TAPER_TRIM) * s[-1])
    if keep.sum() < 8:
        return None
    graze = math.sin(math.radians(PLANE_GRAZE_DEG)) * np.linalg.norm(q, axis=1)
    best, best_res = None, TAPER_RESIDUAL
    for deg in TAPER_TURNS_DEG:
        n = _turned(ref, side, deg)
        n = n if float(np.median(q @ n)) > 0 else -n
        inv_depth = q @ n
        if np.any(inv_depth < graze):
            continue
        pts3 = onto_plane(path2, parent.swept.centres[0], n, k)
        s3 = axis_mod.arc_length(pts3)
        u = s3 / max(float(s3[-1]), 1e-12)
        design = np.column_stack([inv_depth, inv_depth * u])[keep]
        x = np.linalg.lstsq(design, w[keep], rcond=None)[0]
        if x[0] <= 0 or not TAPER_RANGE[0] <= x[1] / x[0] <= TAPER_RANGE[1]:
            continue
        res = float(np.sqrt(np.mean((design @ x - w[keep]) ** 2)) / np.mean(w[keep]))
        if res < best_res:
            best, best_res = n, res
    return best


#: A spout seen with its opening (:func:`opening_plane`): the turns (degrees) of the
#: plane through the parent's axis tried ...
OPENING_TURNS_DEG = tuple(range(-85, 86))
#: ... and the most (degrees) by which the lifted spout's end may leave the opening's
#: normal for the plane to be taken.
OPENING_MAX_DEG = 15.0


def opening_plane(
    parent: Fitted, path2: np.ndarray, opening: tuple[np.ndarray, np.ndarray], k: Intrinsics
) -> np.ndarray | None:
    """The normal of the plane through the parent's axis in which a spout along
    ``path2`` leaves its open end along that end's normal: of the two 3D circles its
    ellipse allows (``opening``: their centres' image point and their normals, camera
    frame, each facing the camera), the one nearer. None where no turn comes within
    :data:`OPENING_MAX_DEG`.

    A spout's opening, a small ellipse, fixes its circle's normal up to that pair but not
    where the spout lies: swept from it on its own, the spout was often placed wrong in
    depth and ran away from the camera instead of towards it. Lifted onto the plane
    through its body's axis (its symmetry, as a handle's), it stays at the body's depth,
    and the plane is the one whose lift ends along the opening's normal."""
    frame = _axis_frame(parent)
    if frame is None or len(path2) < 6:
        return None
    _, ref, side = frame
    centre2, normals = opening
    at_end = np.linalg.norm(path2[-1] - centre2) <= np.linalg.norm(path2[0] - centre2)
    rays = k.ray(path2)
    graze = math.sin(math.radians(PLANE_GRAZE_DEG)) * np.linalg.norm(rays, axis=1)
    best, best_deg = None, OPENING_MAX_DEG
    for deg in OPENING_TURNS_DEG:
        n = _turned(ref, side, deg)
        if np.any(np.abs(rays @ n) < graze):
            continue
        pts3 = onto_plane(path2, parent.swept.centres[0], n, k)
        if np.any(pts3[:, 2] <= 0):
            continue
        out = pts3[-1] - pts3[-4] if at_end else pts3[0] - pts3[3]
        out /= max(float(np.linalg.norm(out)), 1e-12)
        off = min(math.degrees(math.acos(float(np.clip(out @ m, -1.0, 1.0)))) for m in normals)
        if off < best_deg:
            best, best_deg = n, off
    return best


def fit_handle(
    body: Instance, parent: Fitted, k: Intrinsics, *, opening: tuple[np.ndarray, np.ndarray] | None = None
) -> Fitted | None:
    """A profile-less body: its skeleton lifted onto a plane through the parent's axis
    (:func:`tapered_plane` for a part that leaves its parent, :func:`leaves_parent`; else,
    or where the widths tell nothing, :func:`handle_plane`), swept round, or square for a
    cuboid body mask (a bar handle, or the studio's "this handle is a cuboid"), its side
    the mask's width. ``opening``: a spout's opening seen at its end (its ellipse's
    centre and the two normals its circle may have), whose plane
    (:func:`opening_plane`) is taken instead; None where it gives none."""
    pc = parent.swept.centres
    parent2 = k.project(pc)
    # Start the skeleton at its end nearest the parent's axis.
    path2 = axis_mod.skeleton_path(body.mask, parent2[len(parent2) // 2])
    if len(path2) < 4:
        return None
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 40), 2.0)
    if opening is not None:
        plane_n = opening_plane(parent, path2, opening, k)
        if plane_n is None:
            return None
    else:
        # A part that leaves its parent (a spout) has no arc whose symmetry tells its
        # plane: its widths, those of a tapering tube, do.
        plane_n = tapered_plane(parent, path2, body.mask, k) if leaves_parent(parent, path2, k) else None
        if plane_n is None:
            plane_n = handle_plane(body, parent, path2, k)
    pts3 = onto_plane(path2, pc[0], plane_n, k)
    # Radius: half the mask width at the middle of the path, as a circle at that depth.
    mid = len(path2) // 2
    d2 = path2[min(mid + 1, len(path2) - 1)] - path2[mid - 1]
    d2 /= max(np.linalg.norm(d2), 1e-12)
    run = mask_run(body.mask, path2[mid], np.array([-d2[1], d2[0]]))
    width_px = (run[1] - run[0]) if run else 4.0
    r0 = 0.5 * width_px * pts3[mid, 2] / k.f
    if body.cls.is_cylinder:
        swept = sweep_axis(pts3, body.mask, k, ref=plane_n, size0=r0, hold_end=False)
        # The first frame was pinned to r0; use the fitted mid value at both ends instead.
        sizes = swept.sizes.copy()
        sizes[0] = sizes[1]
        axis = bridged_to(parent, SweptAxis(swept.centres, swept.tangents, sizes))
        return Fitted(body, PartKind.CYLINDER, axis, plane_n, False, None, parent=parent.body.name)
    # Square sections, half a side r0, one side in the handle's plane (as a side-view bar's).
    swept = sweep_axis(pts3, body.mask, k, ref=plane_n, size0=1.0, half=(r0, r0), hold_end=False)
    sizes = swept.sizes / swept.sizes[1]
    sizes[0] = 1.0
    axis = bridged_to(parent, SweptAxis(swept.centres, swept.tangents, sizes))
    rect = Rect3D.square_across(axis.centres[0], axis.tangents[0], plane_n, 2 * r0 * float(swept.sizes[1]))
    return Fitted(body, PartKind.CUBOID, axis, plane_n, False, rect, parent=parent.body.name)


#: A profile-less part hangs straight from its parent (a table's leg, a lamp's stem) when
#: its image axis allows a 3D axis within this angle (degrees) of the parent's.
LEG_MAX_DEG = 20.0


def fit_leg(
    body: Instance,
    parent: Fitted,
    k: Intrinsics,
    *,
    coaxial_only: bool = False,
    options: ModelingOptions = ModelingOptions(),
) -> Fitted | None:
    """A straight profile-less part parallel to its parent's axis, standing on one of the
    parent's end faces (the paper: a profile-less body starts from its contact with an
    already built body); None when the body's image axis is not such a line.

    The end of the body's image axis nearest the parent is where it meets the parent, in
    the plane of the parent's end face it hangs from; its ray meets that plane at the
    part's top, and the part runs along the parent's axis to where it projects onto the
    axis's other end."""
    from scipy.ndimage import distance_transform_edt

    pc = parent.swept.centres
    a = pc[-1] - pc[0]
    if np.linalg.norm(a) < 1e-12:
        return None
    a /= np.linalg.norm(a)
    e2 = k.project(pc[[0, -1]])
    ends = _straight_ends(body.mask, BOX_LEG_FILL if parent.kind is PartKind.CUBOID else STRAIGHT_FILL)
    if ends is None or _across(ends, e2):
        # Not a bar along the axis, but maybe a part centred on the parent's axis (a
        # lamp's shade over its base seen without its rim, a squat knob on a lid, whose
        # longer side runs across): it carries that axis on as a stem does.
        carried = coaxial_ends(body.mask, e2) if options.coaxial_carry else None
        ends = ends if carried is None else carried
        if ends is None:
            return None
    # A part hanging from the far end face is seen past the parent's outline; one seen
    # within it is in front of the parent (a kettle's handle seen from its side). A stem
    # rising from the profile's face may be seen within it (a lamp's base from above).
    hangs = _inside_share(body, parent) < LEG_INSIDE_SHARE
    gap = distance_transform_edt(~parent.body.mask)
    h, w = gap.shape
    near = [gap[min(max(int(p[1]), 0), h - 1), min(max(int(p[0]), 0), w - 1)] for p in ends]
    p_top, p_bot = ends if near[0] <= near[1] else ends[::-1]
    # On the parent's image axis (a lamp's stem under its shade) it is the parent's axis
    # carried on, from the centre of the face it leaves; only a part off that line (a
    # table's leg) is placed by where it meets the parent's outline.
    line = (e2[1] - e2[0]) / max(np.linalg.norm(e2[1] - e2[0]), 1e-12)
    off = [abs(float(line[0] * (p - e2[0])[1] - line[1] * (p - e2[0])[0])) for p in (p_top, p_bot)]  # 2D cross
    width = body.mask.sum() / max(float(np.linalg.norm(p_bot - p_top)), 1.0)
    if max(off) <= max(COAXIAL_PX, COAXIAL_SHARE * width):
        for rising, (face, down) in enumerate(((pc[-1], a), (pc[0], -a))):
            face2 = k.project(face[None])[0]
            if not (rising or hangs):
                continue
            if image_step(k, face, down) @ (p_bot - p_top) > 0 and np.linalg.norm(face2 - p_top) < np.linalg.norm(
                face2 - p_bot
            ):
                return _coaxial_leg(body, parent, k, face, down, p_top, p_bot)
    if coaxial_only:
        return None
    r1, r2 = k.ray(np.array([p_top, p_bot]))
    # The part's axis lies in the plane through the camera and its image axis: there,
    # the direction nearest the parent's axis (a thin parent's own axis is a few degrees
    # off, which would walk a long leg off its mask).
    m = np.cross(r1, r2)
    m /= max(np.linalg.norm(m), 1e-12)
    # It hangs from the far end face along the axis, or rises from the profile's face.
    for rising, (face, down) in enumerate(((pc[-1], a), (pc[0], -a))):
        d3 = down - (down @ m) * m
        if np.linalg.norm(d3) < 1e-9 or not (rising or hangs):
            continue
        d3 /= np.linalg.norm(d3)
        if d3 @ down < math.cos(math.radians(LEG_MAX_DEG)) or abs(a @ r1) < 1e-9:
            continue
        top = r1 * ((a @ face) / (a @ r1))
        if top[2] <= 0 or image_step(k, top, d3) @ (p_bot - p_top) <= 0:
            continue
        if not rising or _rises_from_centre(parent, top):
            break
    else:
        return None
    return _leg_between(body, parent, k, top, d3, p_bot)


def _rises_from_centre(parent: Fitted, top: np.ndarray) -> bool:
    """Whether a part starting at ``top``, on the plane of the parent's profile face, may
    rise from that face: a part rising from a face the camera sees starts near its centre
    (a lamp's stem, on its base's image axis or a pixel or two off it), within
    :data:`RISE_CENTRE_SHARE` of the face's radius (a box's: its half-diagonal); one that
    would start out by its rim is a spout leaving there (a kettle's, seen from above).
    A parent without a profile has no face seen, and the test is left out."""
    if parent.profile is None:
        return True
    sw = parent.swept
    t = sw.tangents[0]
    off = top - sw.centres[0]
    off = off - (off @ t) * t
    half = float(sw.sizes[0])
    if isinstance(parent.profile, Rect3D):
        half = 0.5 * math.hypot(parent.profile.width, parent.profile.height)
    return float(np.linalg.norm(off)) <= RISE_CENTRE_SHARE * half


#: A bar rising off its parent's axis from the profile face is a leg (a stem) only when
#: it starts within this share of the face's radius from its centre.
RISE_CENTRE_SHARE = 0.5


#: A part with at least this share of its mask inside its parent's outline (the convex
#: hull of the parent's mask) does not hang from the parent's far end face.
LEG_INSIDE_SHARE = 0.9


#: A leg whose image axis lies within this many pixels, or this share of its width, of its
#: parent's image axis continues the parent's axis.
COAXIAL_PX = 1.5


COAXIAL_SHARE = 0.5


#: A body is a straight bar when it fills this share of its oriented bounding box (a box
#: leg seen obliquely ends in slanted faces: 0.7 to 0.8; a mug's handle: under 0.5) ...
STRAIGHT_FILL = 0.65


#: ... and that box is at least this many times longer than wide.
STRAIGHT_ELONGATION = 2.0
#: A box's profile-less parts (a table's legs) need fill only this share of that box:
#: a leg seen obliquely, or cut where the top's edge hides it, fills its box less, and a
#: box has no curved handle or spout for the fill to keep out, as a round body has. (On
#: generated tables, seed 7008: 0.4-0.5 gave the same six legs stood on the top instead
#: of lifted as handles, 0.55 four; 0.55 for every parent also turned mugs' handles and
#: teapots' spouts into legs.)
BOX_LEG_FILL = 0.5


def coaxial_ends(mask: np.ndarray, axis2: np.ndarray) -> np.ndarray | None:
    """The two ends (2, 2) of a body's extent along the parent's image axis ``axis2``
    (2, 2) when the body is centred on that line, else None.

    Centred: across each slice square to the line, the mask's middle lies within
    :data:`COAXIAL_SHARE` of its half-width of the line, in most slices."""
    ys, xs = np.nonzero(mask)
    if len(xs) < 10:
        return None
    line = axis2[1] - axis2[0]
    if np.linalg.norm(line) < 1e-9:
        return None
    line = line / np.linalg.norm(line)
    rel = np.column_stack([xs, ys]) + 0.5 - axis2[0]
    along, across = rel @ line, rel @ np.array([-line[1], line[0]])
    t = np.floor(along).astype(int)
    t -= t.min()
    lo = np.full(t.max() + 1, np.inf)
    hi = np.full(t.max() + 1, -np.inf)
    np.minimum.at(lo, t, across)
    np.maximum.at(hi, t, across)
    seen = np.isfinite(lo)
    mid, half = 0.5 * (lo[seen] + hi[seen]), 0.5 * (hi[seen] - lo[seen]) + 0.5
    if np.mean(np.abs(mid) <= np.maximum(COAXIAL_PX, COAXIAL_SHARE * half)) < COAXIAL_SLICES:
        return None
    return axis2[0] + np.outer([along.min(), along.max()], line)


#: ... in this share of the slices along the line.
COAXIAL_SLICES = 0.8


#: A bar's image axis runs across its parent's when it is more than this many degrees
#: off the parent's image axis.
ACROSS_DEG = 45.0


def _across(ends: np.ndarray, axis2: np.ndarray) -> bool:
    """Whether the image axis between ``ends`` (2, 2) runs across the parent's image
    axis ``axis2`` (2, 2) (:data:`ACROSS_DEG`)."""
    u, v = ends[1] - ends[0], axis2[1] - axis2[0]
    norm = float(np.linalg.norm(u) * np.linalg.norm(v))
    return norm > 1e-12 and abs(float(u @ v)) < math.cos(math.radians(ACROSS_DEG)) * norm


def _straight_ends(mask: np.ndarray, fill: float = STRAIGHT_FILL) -> np.ndarray | None:
    """The two ends (2, 2) of a straight bar's image axis, or None if the mask is no bar.

    The principal axis of the pixels, not the skeleton: a rectangle's pruned skeleton
    still runs into opposite corners, which tilts it."""
    axes = pixel_axes(mask, 10)
    if axes is None:
        return None
    pts, c, vt = axes
    along, across = (pts - c) @ vt[0], (pts - c) @ vt[1]
    length, width = np.ptp(along) + 1.0, np.ptp(across) + 1.0
    if length < STRAIGHT_ELONGATION * width or len(pts) < fill * length * width:
        return None
    return np.array([c + along.min() * vt[0], c + along.max() * vt[0]])


def _coaxial_leg(
    body: Instance,
    parent: Fitted,
    k: Intrinsics,
    face: np.ndarray,
    down: np.ndarray,
    p_top: np.ndarray,
    p_bot: np.ndarray,
) -> Fitted | None:
    """A part carrying its parent's axis on from the end face ``face`` along ``down``,
    its mask running from ``p_top`` to ``p_bot`` along the parent's image axis.

    It starts where its mask does: at the face for a stem, beyond it for a part held off
    the face (a shade over a lamp's base, its own stem between). A round part's mask runs
    past its axis's ends by the depth of the end caps' ellipses, so the axis is drawn in
    by that much at a free end (as :func:`straight_sweep` does for a profile's far end)."""
    span = float(np.linalg.norm(p_bot - p_top))
    u2 = (p_bot - p_top) / max(span, 1e-12)
    start = _reach(k, face, down, p_top)
    held_off = start > 0
    leg = _leg_between(body, parent, k, face + down * start, down, p_bot)
    if leg is None or not body.cls.is_cylinder:
        return leg
    for _ in range(2):  # the caps' sizes and the ends' places depend on each other
        near, far = (_cap_depth_px(k, leg, end, out) for end, out in ((0, -u2), (-1, u2)))
        top = p_top + u2 * near if held_off else p_top
        if span - near * held_off - far < 0.3 * span:
            break  # caps as deep as the part is long: keep the mask's ends
        again = _leg_between(body, parent, k, face + down * _reach(k, face, down, top), down, p_bot - u2 * far)
        if again is None:
            break
        leg = again
    return leg


def _cap_depth_px(k: Intrinsics, leg: Fitted, end: int, outward: np.ndarray) -> float:
    """How far (pixels) the round section at axis end ``end`` (0 or -1) reaches past that
    end's image along ``outward``, sized as the frames a fifth of the way in are (the end
    frames see the cap's arc, not the sides)."""
    sw = leg.swept
    n = len(sw.sizes)
    inner = sw.sizes[int(0.2 * (n - 1))] if end == 0 else sw.sizes[int(0.8 * (n - 1))]
    c = sw.centres[end]
    sec = k.project(c + inner * (section_points(c, sw.tangents[end], leg.ref, None) - c))
    return max(0.0, float(((sec - k.project(c[None])[0]) @ outward).max()))


def _reach(k: Intrinsics, origin: np.ndarray, d: np.ndarray, p2: np.ndarray) -> float:
    """How far (mm, >= 0) along the 3D line ``origin + t d`` the point lies whose image is
    nearest the pixel ``p2``."""
    ts = np.linspace(0.0, 4.0 * float(np.linalg.norm(origin)), 4000)
    proj = k.project(origin + np.outer(ts, d))
    return float(ts[np.argmin(np.linalg.norm(proj - p2, axis=1))])


def _leg_between(
    body: Instance, parent: Fitted, k: Intrinsics, top: np.ndarray, d3: np.ndarray, p_bot: np.ndarray
) -> Fitted | None:
    """The straight part from ``top`` along ``d3`` to the point that projects nearest
    ``p_bot``, with sections sized to the body's mask."""
    length = _reach(k, top, d3, p_bot)
    if length <= 0:
        return None
    foot = top + d3 * length
    mid = 0.5 * (top + foot)
    m2 = k.project(np.array([top, foot]))
    d2 = (m2[1] - m2[0]) / max(np.linalg.norm(m2[1] - m2[0]), 1e-12)
    run = mask_run(body.mask, k.project(mid[None])[0], np.array([-d2[1], d2[0]]))
    width = ((run[1] - run[0]) if run else 4.0) * mid[2] / k.f
    ref = parent.ref - (parent.ref @ d3) * d3
    if np.linalg.norm(ref) < 1e-9:
        ref = np.cross(d3, [1.0, 0, 0])
    ref /= np.linalg.norm(ref)
    cyl = body.cls.is_cylinder
    prof = None if cyl else Rect3D(top, np.cross(ref, -d3), ref, width, width)
    swept = sweep_axis(
        np.array([top, foot]),
        body.mask,
        k,
        ref=ref,
        size0=width / 2 if cyl else 1.0,
        half=None if cyl else (width / 2, width / 2),
        hold_end=False,
    )
    sizes = swept.sizes.copy()
    sizes[0] = sizes[1]
    if not cyl:
        sizes /= sizes[0]
        assert prof is not None  # made above for a cuboid
        prof = Rect3D(top, prof.u, prof.v, width * swept.sizes[1], width * swept.sizes[1])
    kind = PartKind.CYLINDER if cyl else PartKind.CUBOID
    return Fitted(body, kind, SweptAxis(swept.centres, swept.tangents, sizes), ref, True, prof, parent=parent.body.name)


def legs_on_common_ground(fitted: dict[str, Fitted], k: Intrinsics) -> None:
    """Legs of one parent end on one floor (in place).

    A leg is lifted from where it meets its parent in the image; for a back leg that is
    the parent's near edge, which places it too close and so too short (seen from above,
    its foot comes out above the others'). The farthest-reaching foot marks the floor, a
    plane across the parent's axis; a shorter leg is re-lifted from its foot on that
    floor, up to the parent's face along its own axis."""
    legs: dict[str, list[str]] = {}
    for n, f in fitted.items():
        if f.parent is not None and f.straight and f.parent in fitted:
            legs.setdefault(f.parent, []).append(n)
    for parent, names in legs.items():
        pc = fitted[parent].swept.centres
        a = (pc[-1] - pc[0]) / max(np.linalg.norm(pc[-1] - pc[0]), 1e-12)
        axis = {n: fitted[n].swept.centres[-1] - fitted[n].swept.centres[0] for n in names}
        for down in (a, -a):
            same = [n for n in names if axis[n] @ down > 0]
            if len(same) < 2:
                continue
            reach = {n: float(fitted[n].swept.centres[-1] @ down) for n in same}
            floor = max(reach.values())
            for n in same:
                f = fitted[n]
                d3 = axis[n] / np.linalg.norm(axis[n])
                foot2 = k.project(f.swept.centres[-1][None])[0]
                ray = k.ray(foot2[None])[0]
                if reach[n] >= floor * (1 - 1e-6) or down @ ray <= 1e-9:
                    continue
                foot = ray * (floor / (down @ ray))
                top = foot - d3 * ((floor - float(f.swept.centres[0] @ down)) / (d3 @ down))
                leg = _leg_between(f.body, fitted[parent], k, top, d3, foot2)
                if leg is not None:
                    fitted[n] = leg


#: A profile-less body hangs from the nearest fitted part within this share of the image
#: height (else it is modeled on its own, seen from the side).
NEAR_SHARE = 0.03


class Gaps:
    """Pixel gaps from bodies to fitted parts, each body's distance map made once."""

    def __init__(self) -> None:
        self.dist: dict[str, np.ndarray] = {}

    def nearest(self, body: Instance, fitted: dict[str, Fitted]) -> tuple[str | None, float]:
        from scipy.ndimage import distance_transform_edt

        if not fitted:
            return None, math.inf
        if body.name not in self.dist:
            self.dist[body.name] = distance_transform_edt(~body.mask)
        dist = self.dist[body.name]
        gaps = {name: float(dist[f.body.mask].min()) for name, f in fitted.items()}
        name = min(gaps, key=gaps.__getitem__)
        return name, gaps[name]


def spouts_from_openings(
    fitted: dict[str, Fitted],
    profiles: Mapping[str, Instance],
    unions: Mapping[str, np.ndarray],
    k: Intrinsics,
    height: int,
) -> None:
    """Curved round tubes swept from their own profile that leave a larger straight
    round body they touch (a teapot's spout seen with its opening) hung from that body
    instead, as spouts seen without their opening are (:func:`fit_handle`), in the plane
    through its axis that their opening's normal gives (:func:`opening_plane`); where
    none does, each keeps its own sweep. The body must be the larger: a tap's short base
    has an axis too short to carry its long spout's plane."""
    from scipy.ndimage import distance_transform_edt

    from recognition.modeling.profile_fit import circle_candidates, fit_ellipse

    for name, f in list(fitted.items()):
        prof = profiles.get(f.profile_mask or "")
        if f.straight or f.kind is not PartKind.CYLINDER or f.parent is not None or prof is None:
            continue
        gap = distance_transform_edt(~unions[name])
        near = [
            p
            for n, p in fitted.items()
            if n != name
            and p.straight
            and p.kind is PartKind.CYLINDER
            and p.parent is None
            and p.body.area > f.body.area
            and float(gap[unions.get(n, p.body.mask)].min()) <= NEAR_SHARE * height
        ]
        if not near:
            continue
        parent = max(near, key=lambda p: p.body.area)
        try:
            ellipse = fit_ellipse(prof.mask, prof.source)
            circles = circle_candidates(ellipse, k)
            h = fit_handle(
                replace(f.body, mask=unions[name]),
                parent,
                k,
                opening=(np.asarray(ellipse.centre, float), np.array([c.normal for c in circles])),
            )
        except FIT_FAILURES:
            continue
        if h is not None:  # round, as its body mask is
            # Its own masks, as any part swept from a profile: the body's, and the opening's.
            h.body, h.profile_mask = f.body, f.profile_mask
            fitted[name] = h
