"""Photo + part masks -> part graph: the AutoSweep modeling stage (paper §5), end to end.

1. :mod:`recognition.labelling` pairs profiles with bodies.
2. :mod:`recognition.profile_fit` fits each profile's 3D circle or rectangle.
3. :mod:`recognition.axis` finds each body's axis (straight, or a pruned skeleton).
4. :mod:`recognition.sweep` fits the per-frame sizes along it.
5. Profile-less bodies (handles) are lifted onto their parent's axis plane; elongated
   ones with nothing to attach to are modeled as seen from the side.

The focal length, when not given, comes from a rectangle's vanishing points where they
are finite, and is otherwise a typical camera's (:func:`estimate_focal` says why). The
result is
placed in the part graph's world frame: Z along the first body's outward profile normal
(up for an object seen from above its top), base on the XY plane, scaled so the largest
dimension is ``size_mm``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from autosweep_cad.build import check_sweep
from autosweep_cad.errors import BadInputError, NothingFoundError, PartGraphError
from autosweep_cad.graph import (
    Camera,
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)
from autosweep_cad.mesh import tube_faces

from . import axis as axis_mod
from .labelling import label_instances
from .masks import Instance, MaskSet
from .profile_fit import (
    REFERENCE_DEPTH,
    Circle3D,
    Intrinsics,
    Rect3D,
    circle_candidates,
    fit_ellipse,
    fit_box,
    fit_quad,
    focal_from_quad,
    rectangle_from_quad,
)
from .sweep import FRAMES, SweptAxis, mask_run, section_points, sweep_axis

__all__ = ["ModelingResult", "FittedParts", "fit_parts", "graph_from_fit", "model_from_masks", "DEFAULT_SIZE_MM", "FOV_RANGE_DEG", "NothingFoundError"]

DEFAULT_SIZE_MM = 100.0
#: A focal length from a rectangle's vanishing points is believed within this vertical FoV.
FOV_RANGE_DEG = (20.0, 80.0)
#: Focal length over the image's long side when the image cannot tell it: COLMAP's default
#: for unknown intrinsics (a long-side FoV of 45 degrees).
DEFAULT_FOCAL_PER_SIDE = 1.2
TRAJECTORY_POINTS = 24
#: Masks are fitted at this resolution (long side, pixels) at most; the 3D result is the
#: same at any resolution, and a 1000-px mask costs 4x a 500-px one for no better fit.
WORK_PX = 512


@dataclass
class _Fitted:
    body: Instance
    kind: PartKind
    swept: SweptAxis
    ref: np.ndarray  # section orientation reference (plane normal of the trajectory)
    straight: bool
    profile: Circle3D | Rect3D | None
    parent: str | None = None


@dataclass(frozen=True)
class ModelingResult:
    graph: PartGraph
    focal_px: float
    #: Where the focal length came from: "estimated", "given", or "EXIF" (set by the run).
    focal_from: str
    warnings: tuple[str, ...]
    seconds: dict = field(default_factory=dict)

    @property
    def focal_estimated(self) -> bool:
        return self.focal_from == "estimated"


# ----------------------------------------------------------------------------- one body


def _choose_circle(cands: list[Circle3D], body: np.ndarray, k: Intrinsics) -> tuple[Circle3D, np.ndarray]:
    """The candidate whose axis (into the body) points, in the image, at the body's mass."""
    ys, xs = np.nonzero(body)
    centroid = np.array([xs.mean(), ys.mean()]) + 0.5
    best, best_err, best_dir = cands[0], math.inf, -cands[0].normal
    for c in cands:
        a = -c.normal  # into the body
        p0, p1 = k.project(np.array([c.centre, c.centre + a * c.radius]))
        d = p1 - p0
        want = centroid - p0
        if np.linalg.norm(d) < 1e-9 or np.linalg.norm(want) < 1e-9:
            err = 0.0
        else:
            err = math.acos(np.clip(d @ want / (np.linalg.norm(d) * np.linalg.norm(want)), -1, 1))
        if err < best_err:
            best, best_err, best_dir = c, err, a
    return best, best_dir


def _line_exit(mask: np.ndarray, k: Intrinsics, start: np.ndarray, direction: np.ndarray, length: float) -> float:
    """Largest t in [0, length] with start + t * direction projecting inside the mask
    (walking from the start while inside)."""
    h, w = mask.shape
    ts = np.linspace(0, length, 400)
    p = k.project(start + np.outer(ts, direction))
    xi, yi = np.floor(p[:, 0]).astype(int), np.floor(p[:, 1]).astype(int)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    inside = np.zeros(len(ts), dtype=bool)
    inside[ok] = mask[yi[ok], xi[ok]]
    first_in = np.flatnonzero(inside)
    if first_in.size == 0:
        return 0.0
    i = first_in[0]
    while i + 1 < len(ts) and inside[i + 1]:
        i += 1
    return float(ts[i])


#: A curved body's profile must be seen at least this obliquely: its normal's image,
#: over the profile's radius, at least this share of the radius in pixels.
AXIS_MIN_SHARE = 0.1
#: P(curved) from the trajectory classifier below / above which only one reading is fitted;
#: in between, both are, and the silhouette decides.
CURVED_UNSURE = (0.2, 0.8)


def _fit_body(body: Instance, profile: Instance, union: np.ndarray, k: Intrinsics, p_curved: float | None = None) -> _Fitted:
    """A body capped by a visible profile: fit the profile, the axis and the sweep.

    ``p_curved`` is the trajectory classifier's probability that the axis is curved
    (None: no classifier; the skeleton's shape and the silhouette decide).
    """
    cyl = body.cls.is_cylinder
    box_len = None  # a straight box's length, when the box fit made one
    if cyl:
        circle, a = _choose_circle(circle_candidates(fit_ellipse(profile.mask, profile.source), k), union, k)
        start, size0, half, normal = circle.centre, circle.radius, None, circle.normal
        prof: Circle3D | Rect3D = circle
    else:
        quad = fit_quad(profile.mask, profile.source)
        if p_curved is not None and p_curved > CURVED_UNSURE[1]:
            # A bent bar's outline is no box; only the end face's quadrilateral tells.
            rect = rectangle_from_quad(quad, k)
        else:
            rect, box_len, box_taper = fit_box(quad, profile.mask, union, k)
        normal = rect.normal
        a = -normal
        # Section half-sizes along (ref = rect.v, tangent x ref = rect.u): height, then width.
        start, size0, half = rect.centre, 1.0, (rect.height / 2, rect.width / 2)
        prof = rect
    # Reference for the section frame / trajectory plane: faces the camera, orthogonal to a.
    view = start / np.linalg.norm(start)
    ref = view - (view @ a) * a
    if np.linalg.norm(ref) < 1e-6:
        ref = np.cross(a, [1.0, 0, 0])
    ref /= np.linalg.norm(ref)
    if not cyl:
        ref = prof.v if isinstance(prof, Rect3D) else ref
    start2 = k.project(start[None])[0]
    path2 = axis_mod.skeleton_path(union, start2)
    # The skeleton inside the profile runs into its corners: start at the profile's centre.
    if len(path2):
        h, w = profile.mask.shape
        xi = np.clip(path2[:, 0].astype(int), 0, w - 1)
        yi = np.clip(path2[:, 1].astype(int), 0, h - 1)
        outside = ~profile.mask[yi, xi]
        if outside.any():
            path2 = path2[np.argmax(outside) :]
        path2 = np.vstack([start2, path2])
    u2 = k.project(np.array([start, start + a * size0]))
    sure = p_curved is not None and not CURVED_UNSURE[0] <= p_curved <= CURVED_UNSURE[1]
    if len(path2) < 4 or (sure and p_curved < CURVED_UNSURE[0]):
        straight = True
    elif sure:
        straight = False
    else:
        straight = axis_mod.follows_line(path2, start2, u2[1] - u2[0])
    kind = PartKind.CYLINDER if cyl else PartKind.CUBOID
    if box_len is not None:
        # The box fit already placed the axis against the body's outline.
        a_line, ref_line = a, ref
    else:
        a_line = _rectify_axis(a, start, start2, body.mask & ~profile.mask, k)
        ref_line = ref - (ref @ a_line) * a_line
        ref_line /= np.linalg.norm(ref_line)
    if straight and box_len is not None:
        swept = _box_sweep(union, k, start, a_line, ref_line, box_len, box_taper, prof)
        return _Fitted(body, kind, swept, ref_line, True, prof)
    if straight:
        return _Fitted(body, kind, _straight_sweep(union, k, start, a_line, ref_line, size0, half), ref_line, True, prof)
    # The skeleton bends, and leaves the profile along the profile's normal. A profile
    # whose normal points at the camera (a sliver of an end face, fitted facing it)
    # cannot start a body that runs across the image; the body is modeled without it.
    radius_px = size0 * max(half or (1.0,)) * k.f / start[2]
    if np.linalg.norm(u2[1] - u2[0]) < AXIS_MIN_SHARE * radius_px:
        if not sure:
            return _Fitted(body, kind, _straight_sweep(union, k, start, a_line, ref_line, size0, half), ref_line, True, prof)
        raise BadInputError(profile.source, "the profile's normal points at the camera, not along its body")
    # A fat straight body has a bent skeleton too (its medial axis runs across it), so
    # keep the curved reading only if it explains the mask better.
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 60), 3.0)
    path2 = _extend_to_boundary(path2, union)
    planes = _plane_candidates(a, ref) if cyl else [prof.v, prof.u]
    swept, ref = _lift_in_best_plane(path2, start, planes, union, k, size0, half)
    curved_fit = _Fitted(body, kind, swept, ref, False, prof)
    if sure:
        return curved_fit
    straight_fit = _Fitted(body, kind, _straight_sweep(union, k, start, a_line, ref_line, size0, half), ref_line, True, prof)
    if _silhouette_iou([curved_fit], k, union) > _silhouette_iou([straight_fit], k, union):
        return curved_fit
    return straight_fit


#: Trajectory planes tried for a curved cylinder: the camera-facing plane through the
#: profile's axis turned about that axis by these angles (degrees), the facing one first.
PLANE_TURNS_DEG = tuple(sorted(range(-70, 71, 10), key=abs))
#: A plane that comes within this angle (degrees) of containing a ray of the path lifts it
#: ill-conditioned (depths run off to infinity); it is not tried.
PLANE_GRAZE_DEG = 8.0
#: The end of a sweep whose outline is its end cap, not its sides: left out of the size
#: trend that judges a plane.
PLANE_TREND_END = 0.2


def _plane_candidates(a: np.ndarray, ref: np.ndarray) -> list[np.ndarray]:
    """Normals of the planes through the axis direction ``a``: ``ref`` (facing the
    camera) turned about ``a``."""
    side = np.cross(a, ref)
    return [math.cos(t) * ref + math.sin(t) * side for t in np.radians(PLANE_TURNS_DEG)]


def _onto_plane(path2: np.ndarray, point: np.ndarray, normal: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Where the rays through the image points ``path2`` meet the plane through ``point``
    with ``normal`` (camera frame, unchecked)."""
    rays = k.ray(path2)
    return rays * ((normal @ point) / (rays @ normal))[:, None]


def _image_step(k: Intrinsics, p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The image direction (unnormalized) in which the point ``p`` moves along ``d``."""
    q = k.project(np.array([p, p + d * 1e-3 * np.linalg.norm(p)]))
    return q[1] - q[0]


def _lift(path2: np.ndarray, start: np.ndarray, normal: np.ndarray, k: Intrinsics) -> np.ndarray | None:
    """The image path lifted onto the plane through ``start`` with ``normal``, starting at
    ``start``; None where a ray meets the plane behind the camera or too obliquely."""
    rays = k.ray(path2)
    cos_min = math.sin(math.radians(PLANE_GRAZE_DEG))
    if np.any(np.abs(rays @ normal) < cos_min * np.linalg.norm(rays, axis=1)):
        return None
    pts3 = _onto_plane(path2, start, normal, k)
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


def _lift_in_best_plane(path2, start, normals, union, k, size0, half, *, capped_start: bool = True, hold_end: bool = True) -> tuple[SweptAxis, np.ndarray]:
    """The curved sweep in whichever candidate plane through ``start`` gives the
    steadiest sizes (:func:`_size_roughness`), and that plane's normal; the first
    candidate when none lifts cleanly."""
    best, best_score = None, math.inf
    for n in normals:
        pts3 = _lift(path2, start, n, k)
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
        pts3 = _onto_plane(path2, start, normals[0], k)
        pts3[0] = start
        best = (pts3, normals[0])
    pts3, n = best
    return sweep_axis(pts3, union, k, ref=n, size0=size0, half=half, hold_end=hold_end, inscribed_end=hold_end), n


#: A straight axis is turned onto the image's axis line only within this angle.
RECTIFY_MAX_DEG = 25.0


def _rectify_axis(a: np.ndarray, start: np.ndarray, start2: np.ndarray, rest: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Straight axes rectified against the image: the 3D direction nearest the profile's
    normal whose projection runs from the profile centre through the rest of the body.

    A small or thin profile gives a noisy normal; the body's mass below it fixes the axis's
    image line, and so a plane through the camera centre that the axis must lie in.
    """
    if rest.sum() < 10:
        return a
    ys, xs = np.nonzero(rest)
    target = np.array([xs.mean(), ys.mean()]) + 0.5
    if np.linalg.norm(target - start2) < 2:
        return a
    r1, r2 = k.ray(np.array([start2, target]))
    m = np.cross(r1, r2)
    m /= np.linalg.norm(m)
    b = a - (a @ m) * m
    if np.linalg.norm(b) < 1e-9:
        return a
    b /= np.linalg.norm(b)
    # The projection must point from the profile towards the body, not away.
    if _image_step(k, start, b) @ (target - start2) < 0:
        b = -b
    if math.degrees(math.acos(np.clip(a @ b, -1, 1))) > RECTIFY_MAX_DEG:
        return a
    return b


def _ray_exit(polygon: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    """How far the ray ``origin + s direction`` runs inside a convex polygon (n, 2).

    The end cap's outline crosses the axis line there; for a box that is the near edge of
    its far face, not its lowest corner.
    """
    hull = polygon[_convex_order(polygon)]
    best = 0.0
    for p, q in zip(hull, np.roll(hull, -1, axis=0)):
        e = q - p
        m = np.array([direction, -e]).T
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        s, t = np.linalg.solve(m, p - origin)
        if s > 0 and -1e-9 <= t <= 1 + 1e-9:
            best = max(best, float(s))
    return best


def _convex_order(pts: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    try:
        return ConvexHull(pts).vertices
    except Exception:  # degenerate (collinear) outline
        return np.arange(len(pts))


def _extend_to_boundary(path2: np.ndarray, mask: np.ndarray, share: float = 0.6) -> np.ndarray:
    """A skeleton stops a half-width short of the body's far end; carry the path on along
    its last direction for ``share`` of the way to the mask's boundary (the rest is the
    end cap's own depth)."""
    if len(path2) < 3:
        return path2
    d = path2[-1] - path2[-3]
    if np.linalg.norm(d) < 1e-9:
        return path2
    d /= np.linalg.norm(d)
    h, w = mask.shape
    steps = np.arange(0.5, float(np.hypot(h, w)), 0.5)
    pts = path2[-1] + np.outer(steps, d)
    xi, yi = np.floor(pts[:, 0]).astype(int), np.floor(pts[:, 1]).astype(int)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    inside = np.zeros(len(steps), dtype=bool)
    inside[ok] = mask[yi[ok], xi[ok]]
    out = np.flatnonzero(~inside)
    reach = float(steps[out[0]]) if out.size else 0.0
    if reach < 1.0:
        return path2
    extra = path2[-1] + np.outer(np.linspace(0, share * reach, 6)[1:], d)
    return np.vstack([path2, extra])


def _straight_sweep(union, k, start, a, ref, size0, half) -> SweptAxis:
    """Sweep along the profile's normal, ending where the projected end cap meets the mask."""
    scale_len = REFERENCE_DEPTH * max(union.shape) / k.f * 2
    t_exit = _line_exit(union, k, start, a, scale_len)
    axis3 = np.array([start, start + a * max(t_exit, 1e-3 * scale_len)])
    swept = sweep_axis(axis3, union, k, ref=ref, size0=size0, half=half)
    exit2 = k.project((start + a * t_exit)[None])[0]
    for _ in range(3):  # the end cap's size and the end's place depend on each other
        end = swept.centres[-1]
        d2 = k.project(np.array([end, end + a * 1e-3 * np.linalg.norm(end)]))
        u2 = (d2[1] - d2[0]) / max(float(np.linalg.norm(d2[1] - d2[0])), 1e-12)
        sec = k.project(end + swept.sizes[-1] * (section_points(end, a, ref, half) - end))
        depth_px = _ray_exit(sec, d2[0], u2)
        # Where along the axis does the projection lie depth_px before the mask's exit?
        goal = exit2 - depth_px * u2
        ts = np.linspace(0.02 * t_exit, t_exit, 200)
        proj = k.project(start + np.outer(ts, a))
        t_end = float(ts[np.argmin(np.linalg.norm(proj - goal, axis=1))])
        swept = sweep_axis(np.array([start, start + a * t_end]), union, k, ref=ref, size0=size0, half=half)
    if half is None:
        t_end = _tuned_length(union, k, start, a, ref, size0, t_end)
    return sweep_axis(np.array([start, start + a * t_end]), union, k, ref=ref, size0=size0, half=half, inscribed_end=True)


#: Lengths tried, as multiples of the end-cap estimate, by :func:`_tuned_length`.
LENGTH_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.25, 1.4, 1.6)
#: ... on the masks at this resolution (long side, pixels).
LENGTH_SEARCH_PX = 128


def _tuned_length(union: np.ndarray, k: Intrinsics, start, a, ref, size0: float, t_end: float) -> float:
    """The straight cylinder's length whose swept silhouette best matches the mask.

    The end-cap estimate misses where the body bulges below its profile (a pot under its
    lid) or narrows to a rounded end: there the far outline is no end cap's arc. Each
    candidate is swept and scored by silhouette IoU on the masks at 128 px, so the search
    costs a few full-resolution sweeps' time (fewer frames measured worse: mugs and
    composites lose their bulges)."""
    import cv2

    scale = min(1.0, LENGTH_SEARCH_PX / max(union.shape))
    h, w = max(8, round(union.shape[0] * scale)), max(8, round(union.shape[1] * scale))
    small = cv2.resize(union.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
    ks = Intrinsics(k.f * w / union.shape[1], k.cx * w / union.shape[1], k.cy * h / union.shape[0])
    best, best_iou = t_end, -1.0
    for factor in LENGTH_FACTORS:
        try:
            sw = sweep_axis(np.array([start, start + a * t_end * factor]), small, ks, ref=ref, size0=size0)
        except BadInputError:
            continue
        iou = _silhouette_iou([_Fitted(None, PartKind.CYLINDER, sw, ref, True, None)], ks, small)  # type: ignore[arg-type]
        if iou > best_iou + 1e-9:
            best, best_iou = t_end * factor, iou
    return best


def _box_sweep(union, k, start, a, ref, length, taper, rect: Rect3D) -> SweptAxis:
    """A fitted box as a sweep: its sections scaled linearly to the fitted far end, or
    fitted frame by frame to the mask (a block that bulges) when that explains the mask
    better."""
    axis3 = np.array([start, start + a * length])
    held = SweptAxis(np.linspace(axis3[0], axis3[1], FRAMES), np.tile(a, (FRAMES, 1)), np.linspace(1.0, taper, FRAMES))
    try:
        tapered = sweep_axis(axis3, union, k, ref=ref, size0=1.0, half=(rect.height / 2, rect.width / 2))
    except BadInputError:
        return held
    # Frame by frame, a section can collapse where the mask is thin (an edge-on face);
    # a block keeps at least a quarter of its end face.
    tapered = SweptAxis(tapered.centres, tapered.tangents, np.maximum(tapered.sizes, 0.25))
    probe = [_Fitted(None, PartKind.CUBOID, sw, ref, True, rect) for sw in (held, tapered)]  # type: ignore[arg-type]
    return tapered if _silhouette_iou(probe[1:], k, union) > _silhouette_iou(probe[:1], k, union) else held


def _fit_handle(body: Instance, parent: _Fitted, k: Intrinsics) -> _Fitted | None:
    """A profile-less body: its skeleton lifted onto the parent's axis plane."""
    pc = parent.swept.centres
    axis_dir = pc[-1] - pc[0]
    axis_dir /= np.linalg.norm(axis_dir)
    plane_n = parent.ref
    parent2 = k.project(pc)
    # Start the skeleton at its end nearest the parent's axis.
    path2 = axis_mod.skeleton_path(body.mask, parent2[len(parent2) // 2])
    if len(path2) < 4:
        return None
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 40), 2.0)
    pts3 = _onto_plane(path2, pc[0], plane_n, k)
    # Radius: half the mask width at the middle of the path, as a circle at that depth.
    mid = len(path2) // 2
    d2 = path2[min(mid + 1, len(path2) - 1)] - path2[mid - 1]
    d2 /= max(np.linalg.norm(d2), 1e-12)
    run = mask_run(body.mask, path2[mid], np.array([-d2[1], d2[0]]))
    width_px = (run[1] - run[0]) if run else 4.0
    r0 = 0.5 * width_px * pts3[mid, 2] / k.f
    swept = sweep_axis(pts3, body.mask, k, ref=plane_n, size0=r0, hold_end=False)
    # The first frame was pinned to r0; use the fitted mid value at both ends instead.
    sizes = swept.sizes.copy()
    sizes[0] = sizes[1]
    return _Fitted(body, PartKind.CYLINDER, SweptAxis(swept.centres, swept.tangents, sizes), plane_n, False, None, parent=parent.body.name)


#: A profile-less part hangs straight from its parent (a table's leg, a lamp's stem) when
#: its image axis allows a 3D axis within this angle (degrees) of the parent's.
LEG_MAX_DEG = 20.0


def _fit_leg(body: Instance, parent: _Fitted, k: Intrinsics, *, coaxial_only: bool = False) -> _Fitted | None:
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
    ends = _straight_ends(body.mask)
    if ends is None:
        # Not a bar, but maybe a wide part centred on the parent's axis (a lamp's shade
        # over its base, seen without its rim): it carries that axis on as a stem does.
        ends = _coaxial_ends(body.mask, e2)
        if ends is None:
            return None
    gap = distance_transform_edt(~parent.body.mask)
    h, w = gap.shape
    near = [gap[min(max(int(p[1]), 0), h - 1), min(max(int(p[0]), 0), w - 1)] for p in ends]
    p_top, p_bot = ends if near[0] <= near[1] else ends[::-1]
    # On the parent's image axis (a lamp's stem under its shade) it is the parent's axis
    # carried on, from the centre of the face it leaves; only a part off that line (a
    # table's leg) is placed by where it meets the parent's outline.
    line = (e2[1] - e2[0]) / max(np.linalg.norm(e2[1] - e2[0]), 1e-12)
    off = [abs(float(np.cross(line, p - e2[0]))) for p in (p_top, p_bot)]
    width = body.mask.sum() / max(float(np.linalg.norm(p_bot - p_top)), 1.0)
    if max(off) <= max(COAXIAL_PX, COAXIAL_SHARE * width):
        for face, down in ((pc[-1], a), (pc[0], -a)):
            face2 = k.project(face[None])[0]
            if _image_step(k, face, down) @ (p_bot - p_top) > 0 and np.linalg.norm(face2 - p_top) < np.linalg.norm(face2 - p_bot):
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
    for face, down in ((pc[-1], a), (pc[0], -a)):
        d3 = down - (down @ m) * m
        if np.linalg.norm(d3) < 1e-9:
            continue
        d3 /= np.linalg.norm(d3)
        if d3 @ down < math.cos(math.radians(LEG_MAX_DEG)) or abs(a @ r1) < 1e-9:
            continue
        top = r1 * ((a @ face) / (a @ r1))
        if top[2] > 0 and _image_step(k, top, d3) @ (p_bot - p_top) > 0:
            break
    else:
        return None
    return _leg_between(body, parent, k, top, d3, p_bot)


#: A leg whose image axis lies within this many pixels, or this share of its width, of its
#: parent's image axis continues the parent's axis.
COAXIAL_PX = 1.5
COAXIAL_SHARE = 0.5
#: A body is a straight bar when it fills this share of its oriented bounding box (a box
#: leg seen obliquely ends in slanted faces: 0.7 to 0.8; a mug's handle: under 0.5) ...
STRAIGHT_FILL = 0.65
#: ... and that box is at least this many times longer than wide.
STRAIGHT_ELONGATION = 2.0


def _coaxial_ends(mask: np.ndarray, axis2: np.ndarray) -> np.ndarray | None:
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


def _pixel_axes(mask: np.ndarray, min_pixels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The mask's pixel centres (n, 2), their mean (2,) and principal directions (2, 2),
    longest first; None under ``min_pixels`` pixels."""
    ys, xs = np.nonzero(mask)
    if len(xs) < min_pixels:
        return None
    pts = np.column_stack([xs, ys]) + 0.5
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    return pts, c, vt


def _straight_ends(mask: np.ndarray) -> np.ndarray | None:
    """The two ends (2, 2) of a straight bar's image axis, or None if the mask is no bar.

    The principal axis of the pixels, not the skeleton: a rectangle's pruned skeleton
    still runs into opposite corners, which tilts it."""
    axes = _pixel_axes(mask, 10)
    if axes is None:
        return None
    pts, c, vt = axes
    along, across = (pts - c) @ vt[0], (pts - c) @ vt[1]
    length, width = np.ptp(along) + 1.0, np.ptp(across) + 1.0
    if length < STRAIGHT_ELONGATION * width or len(pts) < STRAIGHT_FILL * length * width:
        return None
    return np.array([c + along.min() * vt[0], c + along.max() * vt[0]])


def _coaxial_leg(body: Instance, parent: _Fitted, k: Intrinsics, face: np.ndarray, down: np.ndarray, p_top: np.ndarray, p_bot: np.ndarray) -> _Fitted | None:
    """A part carrying its parent's axis on from the end face ``face`` along ``down``,
    its mask running from ``p_top`` to ``p_bot`` along the parent's image axis.

    It starts where its mask does: at the face for a stem, beyond it for a part held off
    the face (a shade over a lamp's base, its own stem between). A round part's mask runs
    past its axis's ends by the depth of the end caps' ellipses, so the axis is drawn in
    by that much at a free end (as :func:`_straight_sweep` does for a profile's far end)."""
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


def _cap_depth_px(k: Intrinsics, leg: _Fitted, end: int, outward: np.ndarray) -> float:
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


def _leg_between(body: Instance, parent: _Fitted, k: Intrinsics, top: np.ndarray, d3: np.ndarray, p_bot: np.ndarray) -> _Fitted | None:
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
    swept = sweep_axis(np.array([top, foot]), body.mask, k, ref=ref, size0=width / 2 if cyl else 1.0, half=None if cyl else (width / 2, width / 2), hold_end=False)
    sizes = swept.sizes.copy()
    sizes[0] = sizes[1]
    if not cyl:
        sizes /= sizes[0]
        prof = Rect3D(top, prof.u, prof.v, width * swept.sizes[1], width * swept.sizes[1])
    kind = PartKind.CYLINDER if cyl else PartKind.CUBOID
    return _Fitted(body, kind, SweptAxis(swept.centres, swept.tangents, sizes), ref, True, prof, parent=parent.body.name)


def _legs_on_common_ground(fitted: dict[str, _Fitted], k: Intrinsics) -> None:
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


#: A profile-less body is modeled from the side only when its axis is at least this many
#: times longer than it is wide.
SIDE_VIEW_MIN_ELONGATION = 1.8


def _fit_side_view(body: Instance, k: Intrinsics, square: bool = False) -> _Fitted | None:
    """A cylinder body with no visible profile and nothing to attach to (a bottle or a
    horn seen from the side): its skeleton, carried to both ends, lifted onto the plane
    through its centre that faces the camera, with round sections sized to the mask.

    ``square``: a bent cuboid bar seen from the side, with square sections (the mask
    tells one side of them only); None if its skeleton is straight (that is a box, for
    :func:`_fit_box_side`)."""
    ys, xs = np.nonzero(body.mask)
    centre2 = np.array([xs.mean(), ys.mean()]) + 0.5
    far = np.array([xs.min(), ys.min()]) + 0.5  # any start: the pruned path has two ends
    path2 = axis_mod.skeleton_path(body.mask, far)
    if len(path2) < 4:
        return None
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 60), 3.0)
    path2 = _extend_to_boundary(path2, body.mask)
    path2 = _extend_to_boundary(path2[::-1], body.mask)[::-1]
    length_px = float(np.linalg.norm(np.diff(path2, axis=0), axis=1).sum())
    width_px = _width_across(body.mask, path2)
    squat = length_px < SIDE_VIEW_MIN_ELONGATION * width_px
    if squat:
        # A squat body's skeleton runs across it: its axis is the line it is mirrored
        # about instead (a lamp's shade or a pot seen from the side), if it has one.
        path2 = None if square else _mirror_axis(body.mask)
        if path2 is None:
            return None
        width_px = _width_across(body.mask, path2)
    ray_c = k.ray(centre2[None])[0]
    plane_n = -ray_c / np.linalg.norm(ray_c)
    anchor = ray_c * REFERENCE_DEPTH
    pts3 = _onto_plane(path2, anchor, plane_n, k)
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
        normals = _plane_candidates(chord / np.linalg.norm(chord), plane_n)
        swept, plane_n = _lift_in_best_plane(path2, pts3[0], normals, body.mask, k, 1.0 if square else r0, (r0, r0) if square else None, capped_start=False, hold_end=False)
    if not square:
        sizes = swept.sizes.copy()
        sizes[0] = sizes[1]
        return _Fitted(body, PartKind.CYLINDER, SweptAxis(swept.centres, swept.tangents, sizes), plane_n, straight, None)
    sizes = swept.sizes / swept.sizes[1]
    sizes[0] = 1.0
    t0 = swept.tangents[0]
    v = plane_n - (plane_n @ t0) * t0
    v /= np.linalg.norm(v)
    side = 2 * r0 * float(swept.sizes[1])
    rect = Rect3D(swept.centres[0], np.cross(v, -t0), v, side, side)
    return _Fitted(body, PartKind.CUBOID, SweptAxis(swept.centres, swept.tangents, sizes), plane_n, False, rect)


def _width_across(mask: np.ndarray, path2: np.ndarray) -> float:
    """The mask's width (pixels) across the path at its middle, square to the path there."""
    mid = len(path2) // 2
    d2 = path2[min(mid + 2, len(path2) - 1)] - path2[max(mid - 2, 0)]
    d2 /= max(np.linalg.norm(d2), 1e-12)
    run = mask_run(mask, path2[mid], np.array([-d2[1], d2[0]]))
    return (run[1] - run[0]) if run else 4.0


def _mirror_axis(mask: np.ndarray) -> np.ndarray | None:
    """The ends (2, 2) of the line through the mask's centre that it is most nearly
    mirrored about, of its two principal directions; None if neither mirrors at least
    :data:`MIRROR_MIN_OVERLAP` of it. A body mirrored about both (a cylinder's rectangle)
    takes the one nearer the image's vertical: objects mostly stand."""
    axes = _pixel_axes(mask, 20)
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


def _fit_box_side(body: Instance, k: Intrinsics) -> _Fitted | None:
    """A cuboid body with no visible profile (a book or a box whose top is at eye level):
    a box whose top face is seen edge-on, as the body outline's upper rim, fitted to the
    body like a box with a profile (:func:`recognition.profile_fit.fit_box`)."""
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
    return _Fitted(body, PartKind.CUBOID, _box_sweep(mask, k, start, a, ref, length, taper, rect), ref, True, rect)


def _fit_all(masks: MaskSet, labels, k: Intrinsics, warnings: list[str], curved: dict[str, float] | None = None) -> list[_Fitted]:
    fitted: dict[str, _Fitted] = {}
    unions: dict[str, np.ndarray] = {}
    for body in masks.bodies:
        profs = labels.profiles_of[body.name]
        if not profs:
            continue
        # Its own kind first (labelling lets the other kind cap a body only at a cost).
        prof = max(profs, key=lambda p: (p.cls.is_cylinder == body.cls.is_cylinder, p.area))
        if len(profs) > 1:
            warnings.append(f"{body.name}: {len(profs)} profiles; modeled from the largest of its kind ({prof.name})")
        union = unions[body.name] = body.mask | prof.mask
        try:
            fitted[body.name] = _fit_body(body, prof, union, k, (curved or {}).get(body.name))
        except BadInputError as err:  # a degenerate profile: model the body without it
            warnings.append(f"{err}; {body.name} modeled as a profile-less part")
    pending = [b for b in masks.bodies if b.name not in fitted]
    reach = _Gaps()
    while pending:
        # Labelled attachments first, then the nearest to what is fitted: a part reached
        # only through another (a lamp's shade over its stem) waits for that one and can
        # then hang from it.
        body = min(pending, key=lambda b: (labels.parent_of.get(b.name) is None, reach.nearest(b, fitted)[1]))
        pending.remove(body)
        parent = labels.parent_of.get(body.name)
        if parent is None:
            name, gap = reach.nearest(body, fitted)
            parent = name if gap <= NEAR_SHARE * masks.height else None
        if parent is None or parent not in fitted:
            if body.cls.is_cylinder:
                side, how = _fit_side_view(body, k), "seen from the side (round sections)"
            else:
                # A bar the classifier calls bent is swept along its skeleton; a straight
                # one (or no classifier's word) is a box whose top is seen edge-on.
                bent = (curved or {}).get(body.name, 0.0) > 0.5
                side, how = (_fit_side_view(body, k, square=True), "a bent bar seen from the side (square sections)") if bent else (None, "")
                if side is None:
                    side, how = _fit_box_side(body, k), "a box with its top edge-on"
            if side is None:
                warnings.append(f"{body.name}: no profile and no body within {NEAR_SHARE:.0%} of the image height; skipped")
            else:
                warnings.append(f"{body.name}: no visible profile; modeled as {how}")
                fitted[body.name] = side
            continue
        try:
            h = _fit_leg(body, fitted[parent], k)
            # On another fitted part's axis line, it carries that axis on, touching it or
            # not (a shade over its base, the stem between hidden or in pieces).
            for other in sorted(fitted, key=lambda n: -fitted[n].body.area):
                if h is None and other != parent:
                    h = _fit_leg(body, fitted[other], k, coaxial_only=True)
            h = h or _fit_handle(body, fitted[parent], k)
        except BadInputError as err:
            warnings.append(f"{body.name}: {err}; skipped")
            continue
        if h is None:
            warnings.append(f"{body.name}: too small to find an axis; skipped")
            continue
        fitted[body.name] = h
    _legs_on_common_ground(fitted, k)
    for name, f in fitted.items():
        unions.setdefault(name, f.body.mask)
    _place_by_contact(fitted, unions, k, masks.height)
    return list(fitted.values())


#: Two parts touch where their masks come within this share of the image height.
CONTACT_GAP = 0.02


def _scaled_fit(f: _Fitted, s: float) -> _Fitted:
    """The fitted part scaled by ``s`` about the camera centre: the same image, nearer or
    farther (the one ambiguity of a single view)."""
    sw = f.swept
    prof = f.profile
    if isinstance(prof, Circle3D):
        prof = Circle3D(prof.centre * s, prof.normal, prof.radius * s)
        sizes = sw.sizes * s  # a cylinder's sizes are radii
    elif isinstance(prof, Rect3D):
        prof = Rect3D(prof.centre * s, prof.u, prof.v, prof.width * s, prof.height * s)
        sizes = sw.sizes  # a box's sizes are relative to its rectangle
    else:
        sizes = sw.sizes * s
    return replace(f, swept=SweptAxis(sw.centres * s, sw.tangents, sizes), profile=prof)


def _place_by_contact(fitted: dict[str, _Fitted], unions: dict[str, np.ndarray], k: Intrinsics, height: int) -> None:
    """Put touching parts at a common depth (in place).

    Every part with a profile is fitted with the profile at the same reference depth, so
    stacked parts (a lamp's base and shade, with the stem between) come out at unrelated
    scales. A part and its attached profile-less parts (handles, stems) form one rigid
    group. Starting from the largest group, each group that touches a placed one in the
    image is scaled about the camera centre so that its axis, where the two meet, lies at
    the placed group's axis depth there. Groups that touch nothing keep their own depth.
    """
    from scipy.ndimage import binary_dilation

    def root(n: str) -> str:
        while fitted[n].parent is not None and fitted[n].parent in fitted:
            n = fitted[n].parent
        return n

    groups: dict[str, list[str]] = {}
    for n in fitted:
        groups.setdefault(root(n), []).append(n)
    if len(groups) < 2:
        return
    reach = max(1, int(round(CONTACT_GAP * height)))
    mask = {g: np.logical_or.reduce([unions[n] for n in members]) for g, members in groups.items()}
    grown = {g: binary_dilation(m, iterations=reach) for g, m in mask.items()}
    order = sorted(groups, key=lambda g: -int(mask[g].sum()))
    placed, todo = [order[0]], order[1:]
    while todo:
        best = None
        for g in todo:
            for p in placed:
                touch = grown[p] & mask[g]
                count = int(touch.sum())
                if count and (best is None or count > best[2]):
                    best = (g, p, count, touch)
        if best is None:
            return
        g, p, _, touch = best
        ys, xs = np.nonzero(touch)
        at = np.array([xs.mean(), ys.mean()]) + 0.5

        def depth_at(members: list[str]) -> float:
            """Depth of the group's axis point that projects nearest the contact."""
            centres = np.concatenate([fitted[n].swept.centres for n in members])
            return float(centres[int(np.argmin(np.linalg.norm(k.project(centres) - at, axis=1))), 2])

        s = depth_at(groups[p]) / depth_at(groups[g])
        for n in groups[g]:
            fitted[n] = _scaled_fit(fitted[n], s)
        placed.append(g)
        todo.remove(g)


#: A profile-less body hangs from the nearest fitted part within this share of the image
#: height (else it is modeled on its own, seen from the side).
NEAR_SHARE = 0.03


class _Gaps:
    """Pixel gaps from bodies to fitted parts, each body's distance map made once."""

    def __init__(self) -> None:
        self.dist: dict[str, np.ndarray] = {}

    def nearest(self, body: Instance, fitted: dict[str, _Fitted]) -> tuple[str | None, float]:
        from scipy.ndimage import distance_transform_edt

        if not fitted:
            return None, math.inf
        if body.name not in self.dist:
            self.dist[body.name] = distance_transform_edt(~body.mask)
        dist = self.dist[body.name]
        gaps = {name: float(dist[f.body.mask].min()) for name, f in fitted.items()}
        name = min(gaps, key=gaps.get)
        return name, gaps[name]


# ----------------------------------------------------------------------------- silhouettes


def _silhouette_iou(fitted: list[_Fitted], k: Intrinsics, target: np.ndarray) -> float:
    from .render import Intrinsics as RK
    from .render import rasterize

    verts, faces, off = [], [], 0
    for f in fitted:
        v, fc = _tube_mesh(f)
        verts.append(v)
        faces.append(fc + off)
        off += len(v)
    h, w = target.shape
    r = rasterize(np.concatenate(verts), np.concatenate(faces), RK(w, h, k.f, k.f, k.cx, k.cy))
    inter = (r.hit & target).sum()
    union = (r.hit | target).sum()
    return float(inter / max(union, 1))


def _tube_mesh(f: _Fitted, m: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A quick closed mesh of a fitted sweep in the camera frame (for scoring)."""
    half = None
    if isinstance(f.profile, Rect3D):
        half = (f.profile.height / 2, f.profile.width / 2)  # along (ref, tangent x ref)
    rings = [c + s * (section_points(c, t, f.ref, half, m) - c) for c, t, s in zip(f.swept.centres, f.swept.tangents, f.swept.sizes)]
    v = np.concatenate(rings + [f.swept.centres[[0, -1]]])
    faces = tube_faces(len(rings), len(rings[0]))
    # Both windings: the scorer culls back faces and this mesh's orientation varies.
    return v, np.concatenate([faces, faces[:, ::-1]])


def _downsample(masks: MaskSet, px: int) -> tuple[MaskSet, float]:
    scale = px / max(masks.width, masks.height)
    if scale >= 1:
        return masks, 1.0
    from PIL import Image

    w, h = max(8, round(masks.width * scale)), max(8, round(masks.height * scale))
    inst = tuple(Instance(i.cls, i.number, np.asarray(Image.fromarray(i.mask.astype(np.uint8) * 255).resize((w, h), Image.BILINEAR)) >= 128, i.source) for i in masks.instances)
    inst = tuple(i for i in inst if i.mask.any())
    return MaskSet(w, h, inst, masks.warnings), w / masks.width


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


# ----------------------------------------------------------------------------- world frame


def _to_graph(fitted: list[_Fitted], k: Intrinsics, width: int, height: int, size_mm: float, name: str, warnings: list[str]) -> PartGraph:
    first = next((f for f in fitted if f.profile is not None), None)
    # Up: the first profile's outward normal; with none (side views only), the image's up.
    up = first.profile.normal.copy() if first is not None else np.array([0.0, -1.0, 0.0])
    up /= np.linalg.norm(up)
    x = np.array([1.0, 0, 0]) - up[0] * up
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0, 1.0, 0]) - up[1] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    basis = np.stack([x, y, up], axis=1)  # columns: world axes in camera coordinates
    # Sample the surfaces to place and scale the model.
    surf = np.concatenate([_tube_mesh(f, 16)[0] for f in fitted])
    local = surf @ basis
    lo, hi = local.min(axis=0), local.max(axis=0)
    scale = size_mm / float((hi - lo).max())
    # World origin: base centre, in camera coordinates (after scaling about the camera).
    origin_local = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    origin_cam = basis @ origin_local * scale

    def world(p: np.ndarray) -> np.ndarray:
        return (np.atleast_2d(p) * scale - origin_cam) @ basis

    parts = []
    counters: dict[str, int] = {}
    names_of: dict[str, str] = {}
    for f in fitted:
        stem = "body" if f.parent is None else "leg" if f.straight else "handle"
        if f.kind is PartKind.CUBOID and f.parent is None:
            stem = "box"
        n = counters.get(stem, 0)
        counters[stem] = n + 1
        names_of[f.body.name] = f"{stem}_{n}"
    for f in fitted:
        centres = world(f.swept.centres)
        plane_n = f.ref @ basis
        plane_n /= np.linalg.norm(plane_n)
        # Project the points exactly into the plane (float noise).
        origin = centres[0]
        centres = centres - np.outer((centres - origin) @ plane_n, plane_n)
        if f.straight:
            pts = centres[[0, -1]]
            curve = CurveKind.LINE
        else:
            idx = np.unique(np.linspace(0, len(centres) - 1, TRAJECTORY_POINTS).round().astype(int))
            pts = centres[idx]
            curve = CurveKind.SPLINE
        sizes = f.swept.sizes
        scales = tuple(float(s / sizes[0]) for s in sizes)
        if isinstance(f.profile, Rect3D):
            profile = Rectangle(float(f.profile.width * scale), float(f.profile.height * scale), 0.0)
        else:
            profile = Circle(float(sizes[0] * scale))
        part = Part(
            name=names_of[f.body.name],
            kind=f.kind,
            profile=profile,
            trajectory=Trajectory(curve, TrajectoryPlane(tuple(float(c) for c in origin), tuple(float(c) for c in plane_n)), tuple(tuple(float(c) for c in p) for p in pts)),
            scales=scales,
            parent=names_of.get(f.parent) if f.parent else None,
        )
        parts.append(_sweepable(part, centres))
    # world_from_camera: p_w = B^T (p_c - O)  =>  R = B^T, t = -B^T O.
    m = np.eye(4)
    m[:3, :3] = basis.T
    m[:3, 3] = -basis.T @ origin_cam
    cam = Camera(width, height, k.f, k.f, k.cx, k.cy, tuple(tuple(float(v) for v in row) for row in m))
    # A part the fit left outside the graph's rules (a size below the floor, say) is
    # dropped with its attached parts and a warning; the rest of the model stands.
    while True:
        try:
            return PartGraph(parts=tuple(parts), camera=cam, name=name).validated()
        except PartGraphError as err:
            bad = err.where.split(".", 1)[0]
            if len(parts) < 2 or bad not in {p.name for p in parts}:
                raise
            gone = {bad} | {p.name for p in parts if p.parent == bad}
            parts = [p for p in parts if p.name not in gone]
            warnings.append(f"{', '.join(sorted(gone))}: dropped ({err.what})")


#: Ever smoother, sparser trajectories tried when a fitted curve bends tighter than its
#: profile: (Gaussian sigma in frames, number of spline points, share of frames cut at
#: each end, where skeleton ends hook).
SMOOTHING_LADDER = ((2.0, 16, 0.0), (2.0, 12, 0.06), (4.0, 10, 0.06), (8.0, 7, 0.1), (16.0, 5, 0.1))


def _scaled_profile(profile, factor: float):
    if isinstance(profile, Circle):
        return Circle(profile.radius * factor)
    return Rectangle(profile.width * factor, profile.height * factor, profile.angle_deg)


#: Where a fitted section is wider than its bend allows, it is thinned to this share of
#: the bend's radius.
BEND_CLEARANCE = 0.85


def _thinned_at_bends(part: Part) -> Part | None:
    """The part with its sections thinned where the axis bends tighter than they are wide.

    Across a bend the mask is wider than the tube (the run across the projected axis cuts
    the bend obliquely), so the fitted size is too large exactly where the check fails;
    thinning it there keeps the fitted path, where smoothing the path would straighten
    the whole part."""
    from autosweep_cad.build import sweep_path

    try:
        path = sweep_path(part)
    except (PartGraphError, ValueError):
        return None
    s = path.samples
    half = part.profile.half_extent_in_plane()
    frac = s.arclength / max(float(s.arclength[-1]), 1e-12)
    m = len(part.scales)
    scales = np.array(part.scales, dtype=float)
    for i in range(m):
        # The tightest bend within a frame's reach of this frame.
        near = np.abs(frac - i / (m - 1)) <= 1.0 / (m - 1)
        curv = float(s.curvature[near].max()) if near.any() else 0.0
        if curv > 0:
            scales[i] = min(scales[i], BEND_CLEARANCE / (curv * half))
    if np.allclose(scales, part.scales):
        return None
    return replace(part, profile=_scaled_profile(part.profile, float(scales[0] / part.scales[0])), scales=tuple(float(v) for v in scales / scales[0]))


def _sweepable(part: Part, centres: np.ndarray) -> Part:
    """The part itself if its sweep is valid, else the first smoother trajectory that is
    (a kinked skeleton bends tighter than the tube around it), else a straight one."""
    from scipy.ndimage import gaussian_filter1d

    def ok(p: Part) -> bool:
        try:
            check_sweep(p)
            return True
        except PartGraphError:
            return False

    if part.trajectory.curve is CurveKind.LINE or ok(part):
        return part
    thinned = _thinned_at_bends(part)
    if thinned is not None and ok(thinned):
        return thinned
    normal = np.asarray(part.trajectory.plane.normal)
    origin = np.asarray(part.trajectory.plane.origin)
    for sigma, n, trim in SMOOTHING_LADDER:
        cut = int(round(trim * len(centres)))
        kept = centres[cut : len(centres) - cut]
        scales = np.asarray(part.scales)
        scales = scales[int(round(trim * len(scales))) : len(scales) - int(round(trim * len(scales)))]
        smooth = np.column_stack([gaussian_filter1d(kept[:, i], sigma, mode="nearest") for i in range(3)])
        idx = np.unique(np.linspace(0, len(smooth) - 1, n).round().astype(int))
        pts = smooth[idx] - np.outer((smooth[idx] - origin) @ normal, normal)
        candidate = replace(
            part,
            trajectory=replace(part.trajectory, points=tuple(tuple(float(c) for c in p) for p in pts)),
            scales=tuple(float(v) for v in scales / scales[0]) if len(scales) >= 2 else part.scales,
            profile=_scaled_profile(part.profile, float(scales[0])) if len(scales) >= 2 else part.profile,
        )
        if ok(candidate):
            return candidate
    return replace(part, trajectory=replace(part.trajectory, curve=CurveKind.LINE, points=(part.trajectory.points[0], part.trajectory.points[-1])))


@dataclass(frozen=True)
class FittedParts:
    """The modeling stage up to its part graph: every part fitted in the camera frame.

    The half of the stage that needs no CAD kernel (masks, numpy, the classifier); the
    graph itself is checked against the kernel's sweep (:func:`graph_from_fit`). A cold
    ``autosweep run`` fits in a worker process while the CLI imports the kernel."""

    fitted: tuple
    focal_px: float  # at the masks' full resolution
    width: int
    height: int
    estimated: bool
    warnings: tuple[str, ...]
    seconds: dict


def fit_parts(masks: MaskSet, *, focal_px: float | None = None, classifier=None) -> FittedParts:
    """Labelling, classification, focal length and the fit of every part (see
    :func:`model_from_masks`)."""
    t0 = time.perf_counter()
    full_w, full_h = masks.width, masks.height
    masks, work_scale = _downsample(masks, WORK_PX)
    warnings = list(masks.warnings)
    labels = label_instances(masks)
    for p in labels.unassigned:
        warnings.append(f"{p.source}: no body within 3% of the image height; profile skipped")
    t1 = time.perf_counter()
    cx, cy = masks.width / 2, masks.height / 2
    estimated = focal_px is None
    curved = None
    if classifier is not None:
        profiles = masks.union(masks.profiles)
        curved = {b.name: classifier.p_curved(b.mask, profiles) for b in masks.bodies}
    t_classify = time.perf_counter()
    f = estimate_focal(masks, labels, cx, cy) if estimated else float(focal_px) * work_scale
    t2 = time.perf_counter()
    fitted = _fit_all(masks, labels, Intrinsics(f, cx, cy), warnings, curved)
    if not fitted:
        raise NothingFoundError("masks", "no part could be modeled (no body has a visible profile or an axis to sweep)")
    t3 = time.perf_counter()
    seconds = {"labelling": t1 - t0, "classify": t_classify - t1, "focal": t2 - t_classify, "fit": t3 - t2}
    # The camera-frame geometry is the same at full resolution; only the intrinsics scale.
    return FittedParts(tuple(fitted), f / work_scale, full_w, full_h, estimated, tuple(warnings), seconds)


def graph_from_fit(fit: FittedParts, *, size_mm: float = DEFAULT_SIZE_MM, name: str = "model") -> ModelingResult:
    """The fitted parts as a validated part graph, each sweep checked by the kernel."""
    t0 = time.perf_counter()
    warnings = list(fit.warnings)
    k = Intrinsics(fit.focal_px, fit.width / 2, fit.height / 2)
    graph = _to_graph(list(fit.fitted), k, fit.width, fit.height, size_mm, name, warnings)
    seconds = {**fit.seconds, "graph": time.perf_counter() - t0}
    return ModelingResult(graph, fit.focal_px, "estimated" if fit.estimated else "given", tuple(warnings), seconds)


def model_from_masks(
    masks: MaskSet,
    *,
    focal_px: float | None = None,
    size_mm: float = DEFAULT_SIZE_MM,
    name: str = "model",
    classifier=None,
) -> ModelingResult:
    """The modeling stage: validated masks in, a validated part graph out.

    ``classifier``: the straight/curved trajectory classifier
    (:class:`recognition.trajectory_class.TrajectoryClassifier`, or anything with its
    ``p_curved(body, profiles)``); None leaves the choice to the geometry.
    """
    return graph_from_fit(fit_parts(masks, focal_px=focal_px, classifier=classifier), size_mm=size_mm, name=name)
