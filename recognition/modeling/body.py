"""A body with a visible profile (paper §5.3-5.4): the fitted end face, the axis from it
(straight, or the skeleton lifted onto a plane), the per-frame sizes along it, and the
length searched against the silhouette.
"""

from __future__ import annotations

import math

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import (
    PartKind,
)
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance
from recognition.modeling import axis as axis_mod
from recognition.modeling.box_fit import fit_box
from recognition.modeling.fitted import Fitted, silhouette_iou
from recognition.modeling.options import ModelingOptions
from recognition.modeling.planes import ends_hidden, given_plane, image_step, lift_in_best_plane, plane_candidates
from recognition.modeling.profile_fit import (
    REFERENCE_DEPTH,
    Circle3D,
    Ellipse,
    Rect3D,
    circle_candidates,
    fit_ellipse,
    fit_quad,
    rectangle_along,
    rectangle_from_quad,
)
from recognition.modeling.sweep import FRAMES, SweptAxis, section_points, sweep_axis


def _choose_circle(cands: list[Circle3D], body: np.ndarray, k: Intrinsics) -> Circle3D:
    """The candidate whose axis (into the body) points, in the image, at the body's mass."""
    ys, xs = np.nonzero(body)
    centroid = np.array([xs.mean(), ys.mean()]) + 0.5
    best, best_err = cands[0], math.inf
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
            best, best_err = c, err
    return best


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


def _end_face(
    profile: Instance, union: np.ndarray, k: Intrinsics, cyl: bool, p_curved: float | None
) -> tuple[Circle3D | Rect3D, np.ndarray, np.ndarray, float, tuple[float, float] | None, float | None, float]:
    """The fitted end face: the 3D circle or rectangle, the axis direction ``a`` away from
    it, the sweep's start, its first size and section half-sizes, and for a straight box
    the length and taper the box fit found (None, 1.0 otherwise)."""
    if cyl:
        circle = tube_end_face(profile, union, k)
        return circle, -circle.normal, circle.centre, circle.radius, None, None, 1.0
    quad = fit_quad(profile.mask, profile.source)
    box_len, box_taper = None, 1.0
    if p_curved is not None and p_curved > CURVED_UNSURE[1]:
        # A bent bar's outline is no box; its end face and the way its body leaves it tell.
        rect = bar_end_face(quad, profile.mask, union, k)
    else:
        rect, box_len, box_taper = fit_box(quad, profile.mask, union, k)
    # Section half-sizes along (ref = rect.v, tangent x ref = rect.u): height, then width.
    return rect, -rect.normal, rect.centre, 1.0, (rect.height / 2, rect.width / 2), box_len, box_taper


def tube_end_face(profile: Instance, union: np.ndarray, k: Intrinsics, ellipse: Ellipse | None = None) -> Circle3D:
    """A round body's end face: the 3D circle, of the two its profile's ellipse allows,
    whose axis into the body points, in the image, at the body's mass (its normal
    points out of the body). ``ellipse``: the profile's, where the caller fitted it
    already (the focal search tries one profile at many focal lengths)."""
    if ellipse is None:
        ellipse = fit_ellipse(profile.mask, profile.source)
    return _choose_circle(circle_candidates(ellipse, k), union, k)


#: Where a bent bar leaves its end face, its axis is read from the face's centre to the
#: skeleton's point this many times the face's size (the root of its area) away: nearer,
#: the skeleton still runs inside the face's corner; farther, it has bent.
LEAVING_REACH = 1.5


def bar_end_face(quad: np.ndarray, face: np.ndarray, union: np.ndarray, k: Intrinsics) -> Rect3D:
    """A bent bar's end face: square in 3D with its normal seen along the body where it
    leaves the face (:func:`rectangle_along`); where the body gives no direction, or no
    normal explains it, the quadrilateral's vanishing points alone."""
    start2 = quad.mean(axis=0)
    path2 = _skeleton_from_profile(union, face, start2)
    reach = np.linalg.norm(path2 - start2, axis=1) >= LEAVING_REACH * math.sqrt(float(face.sum()))
    rect = rectangle_along(quad, k, path2[int(np.argmax(reach))] - start2) if reach.any() else None
    return rect if rect is not None else rectangle_from_quad(quad, k)


def fit_body(
    body: Instance,
    profile: Instance,
    union: np.ndarray,
    k: Intrinsics,
    p_curved: float | None = None,
    options: ModelingOptions = ModelingOptions(),
    *,
    edges: np.ndarray | None = None,
    end: tuple[float, float] | None = None,
    occluders: np.ndarray | None = None,
) -> Fitted:
    """A body capped by a visible profile: fit the profile, the axis and the sweep.

    ``p_curved`` is the trajectory classifier's probability that the axis is curved
    (None: no classifier; the skeleton's shape and the silhouette decide). ``edges``: the
    photo's edge map (H, W) in [0, 1] at the masks' resolution, which a straight body's
    sizes are also fitted to (:func:`recognition.modeling.sweep.edge_runs`); None: the
    masks alone. ``end``: the pixel (x, y), at the masks' resolution, where the body's
    axis ends in the image (the 3-Sweep axis stroke's snapped end); a straight cylinder's
    length then follows from it (:func:`length_to_pixel`) instead of from the mask's
    outline and the silhouette search (a box keeps its box fit's). None: the masks alone.
    ``occluders``: other parts' pixels, which a straight body's sections are measured across.
    """
    cyl = body.cls.is_cylinder
    prof, a, start, size0, half, box_len, box_taper = _end_face(profile, union, k, cyl, p_curved)
    ref = _section_ref(start, a, cyl, prof)
    start2 = k.project(start[None])[0]
    path2 = _skeleton_from_profile(union, profile.mask, start2)
    u2 = k.project(np.array([start, start + a * size0]))
    straight, sure = _reads_straight(path2, start2, u2, p_curved)
    if box_len is not None:
        # The box fit already placed the axis against the body's outline.
        a_line, ref_line = a, ref
    else:
        a_line, ref_line = _line_axis(a, ref, start, start2, body.mask & ~profile.mask, k)
    end2 = None if end is None else np.asarray(end, dtype=float)
    cap = profile.mask if options.occlusion else None

    def line(e: np.ndarray | None) -> Fitted:
        if box_len is not None:
            # The box fit's length (and taper), also where a bent skeleton is weighed
            # against the line (a fat box's medial axis runs into its corners): the
            # mask's exit along the axis is a far corner's, not the far face's; nor a
            # known far end (see box_sweep).
            assert isinstance(prof, Rect3D)  # only the box fit sets a length
            swept = box_sweep(union, k, start, a_line, ref_line, box_len, box_taper, prof)
        else:
            swept = straight_sweep(
                union, k, start, a_line, ref_line, size0, half, edges=e, end=end2, occluders=occluders, cap=cap
            )
        return Fitted(body, _kind(cyl), swept, ref_line, True, prof)

    if straight:
        return line(edges)
    # The skeleton bends, and leaves the profile along the profile's normal. A profile
    # whose normal points at the camera (a sliver of an end face, fitted facing it)
    # cannot start a body that runs across the image; the body is modeled without it.
    if _faces_camera(start, a, size0 * max(half or (1.0,)), k):
        if not sure:
            return line(edges)
        raise BadInputError(profile.source, "the profile's normal points at the camera, not along its body")
    # A fat straight body has a bent skeleton too (its medial axis runs across it), so
    # keep the curved reading only if it explains the mask better.
    path2 = axis_mod.smooth_polyline(axis_mod.resample(path2, 60), 3.0)
    path2 = extend_to_boundary(path2, union)
    swept, ref = lift_in_best_plane(
        path2, start, _curved_planes(prof, a, ref, path2, k, options), union, k, size0, half, recentre=options.recentre
    )
    curved_fit = Fitted(body, _kind(cyl), swept, ref, False, prof)
    if sure:
        return curved_fit
    # The curved sweep is fitted to the mask alone, and so is the straight one it is
    # judged against (fitted to the edges as well, it would match the mask less).
    straight_fit = line(None)
    if silhouette_iou([curved_fit], k, union) > silhouette_iou([straight_fit], k, union):
        return curved_fit
    return straight_fit if edges is None else line(edges)


def _curved_planes(
    prof: Circle3D | Rect3D, a: np.ndarray, ref: np.ndarray, path2: np.ndarray, k: Intrinsics, options: ModelingOptions
) -> list[np.ndarray]:
    """The normals of the planes a curved body's axis is tried in: a round tube's turn
    about its profile's axis ``a``; a bar bends about one of its face's sides, and its
    far end showed no face (:func:`ends_hidden`). Plane search off: the first only; a
    given ``bend_plane`` (a diagnostic): that one, on the side of the first."""
    if options.bend_plane is not None:
        return given_plane(options.bend_plane, ref)
    if isinstance(prof, Circle3D):
        planes = plane_candidates(a, ref)
    else:
        planes = [prof.v, prof.u]
        if options.plane_search:
            planes = ends_hidden(path2, prof.centre, planes, k, first=False) or planes
    return planes if options.plane_search else planes[:1]


def _faces_camera(start: np.ndarray, a: np.ndarray, radius: float, k: Intrinsics) -> bool:
    """Whether the profile's axis ``a`` is seen too short to leave it along: its image
    over the profile's radius (a rectangle's half-size) under :data:`AXIS_MIN_SHARE` of
    that radius's image. (The two once had different units for a rectangle, whose
    ``size0`` is 1 and half-sizes absolute, and nearly every bent bar's face was refused.)"""
    tip2 = k.project(np.array([start, start + a * radius]))
    return bool(np.linalg.norm(tip2[1] - tip2[0]) < AXIS_MIN_SHARE * radius * k.f / start[2])


def _kind(cyl: bool) -> PartKind:
    return PartKind.CYLINDER if cyl else PartKind.CUBOID


def _reads_straight(path2: np.ndarray, start2: np.ndarray, u2: np.ndarray, p_curved: float | None) -> tuple[bool, bool]:
    """Whether the axis is read straight, and whether the classifier was sure of it
    (outside :data:`CURVED_UNSURE`); unsure, the skeleton's shape decides."""
    sure = p_curved is not None and not CURVED_UNSURE[0] <= p_curved <= CURVED_UNSURE[1]
    if len(path2) < 4 or (sure and p_curved is not None and p_curved < CURVED_UNSURE[0]):
        return True, sure
    if sure:
        return False, sure
    return axis_mod.follows_line(path2, start2, u2[1] - u2[0]), sure


def _line_axis(a, ref, start, start2, side_mask, k) -> tuple[np.ndarray, np.ndarray]:
    """A straight body's axis, rectified against its side's outline, and its section
    reference made orthogonal to it."""
    a_line = _rectify_axis(a, start, start2, side_mask, k)
    ref_line = ref - (ref @ a_line) * a_line
    return a_line, ref_line / np.linalg.norm(ref_line)


def _section_ref(start: np.ndarray, a: np.ndarray, cyl: bool, prof: Circle3D | Rect3D) -> np.ndarray:
    """Reference for the section frame / trajectory plane: for a circle, the direction
    towards the camera made orthogonal to the axis ``a``; for a rectangle, its ``v``."""
    view = start / np.linalg.norm(start)
    ref = view - (view @ a) * a
    if np.linalg.norm(ref) < 1e-6:
        ref = np.cross(a, [1.0, 0, 0])
    ref /= np.linalg.norm(ref)
    if not cyl:
        ref = prof.v if isinstance(prof, Rect3D) else ref
    return ref


def _skeleton_from_profile(union: np.ndarray, profile_mask: np.ndarray, start2: np.ndarray) -> np.ndarray:
    """The body's skeleton path (n, 2) from the profile's image centre ``start2``: the
    part inside the profile is dropped and the path starts at the centre itself."""
    path2 = axis_mod.skeleton_path(union, start2)
    # The skeleton inside the profile runs into its corners: start at the profile's centre.
    if len(path2):
        h, w = profile_mask.shape
        xi = np.clip(path2[:, 0].astype(int), 0, w - 1)
        yi = np.clip(path2[:, 1].astype(int), 0, h - 1)
        outside = ~profile_mask[yi, xi]
        if outside.any():
            path2 = path2[np.argmax(outside) :]
        path2 = np.vstack([start2, path2])
    return path2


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
    if image_step(k, start, b) @ (target - start2) < 0:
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


def extend_to_boundary(path2: np.ndarray, mask: np.ndarray, share: float = 0.6) -> np.ndarray:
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


#: A far end's pixel gives a length only where the axis runs at least this many degrees
#: off that pixel's ray (nearer, the ray and the line are nearly one, and a pixel moves
#: the end far along it).
END_RAY_MIN_DEG = 5.0


def length_to_pixel(end2: np.ndarray, k: Intrinsics, start: np.ndarray, a: np.ndarray) -> float | None:
    """How far along the axis line ``start + t a`` (camera frame, ``a`` a unit vector)
    its point nearest the ray back-projected from the pixel ``end2`` (2,) lies: the
    length of a straight body whose far end's centre is seen at ``end2``. None where the
    axis runs within :data:`END_RAY_MIN_DEG` of that ray or the point is not ahead of
    the start."""
    r = k.ray(end2[None])[0]
    r /= np.linalg.norm(r)
    b = float(a @ r)
    if 1 - b * b < math.sin(math.radians(END_RAY_MIN_DEG)) ** 2:
        return None
    # d/dt and d/du of |start + t a - u r|^2 vanish: t + start.a = u b, u = start.r + t b.
    t = (b * float(start @ r) - float(start @ a)) / (1 - b * b)
    return t if t > 0 else None


#: Rounds of :func:`_length_to_end`'s correction for where a round far end's ellipse
#: is seen (it moves by a fraction of a pixel after the first).
END_ROUNDS = 2


def _rim_centre(k: Intrinsics, centre: np.ndarray, a: np.ndarray, ref: np.ndarray, radius: float) -> np.ndarray:
    """The image (2,) of a circle's ellipse's centre (the circle about ``centre``, normal to
    ``a``, of ``radius``): under perspective not the image of the circle's centre (on the
    generated cans, up to 7 px from it)."""
    import cv2

    e1 = ref - (ref @ a) * a
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    phi = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    rim = k.project(centre + radius * (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)))
    (cx, cy), _, _ = cv2.fitEllipseDirect(rim.astype(np.float32))
    return np.array([cx, cy])


def _length_to_end(union, k, start, a, ref, size0, half, end2: np.ndarray, occluders=None, cap=None) -> float | None:
    """The straight axis's length whose far end is seen at ``end2`` (2,): a box face's
    centre is seen where its diagonals cross, at its centre's image
    (:func:`length_to_pixel`); a round end's centre is seen where its ellipse's centre
    is (the strokes' axis ends there, :func:`_rim_centre`), so the length is corrected
    for that offset at the far end's fitted size, in :data:`END_ROUNDS` rounds."""
    t = length_to_pixel(end2, k, start, a)
    if t is None or half is not None:
        return t
    for _ in range(END_ROUNDS):
        swept = sweep_axis(
            np.array([start, start + a * t]), union, k, ref=ref, size0=size0, occluders=occluders, cap=cap
        )
        far = start + a * t
        offset = _rim_centre(k, far, a, ref, float(swept.sizes[-1])) - k.project(far[None])[0]
        if not np.isfinite(offset).all():
            break
        t_next = length_to_pixel(end2 - offset, k, start, a)
        if t_next is None:
            break
        t = t_next
    return t


def straight_sweep(
    union,
    k,
    start,
    a,
    ref,
    size0,
    half,
    *,
    edges: np.ndarray | None = None,
    end: np.ndarray | None = None,
    occluders: np.ndarray | None = None,
    cap: np.ndarray | None = None,
) -> SweptAxis:
    """Sweep along the profile's normal, ending where the projected end cap meets the mask.

    ``edges``: the final sweep's sizes are also fitted to the photo's edges
    (:func:`sweep_axis`); the length is the mask's alone, found as without them (the
    length search jumps between factors, and a size that moves a fraction of a pixel
    would move the end by a tenth of the length). ``end``: the pixel (2,) where the axis
    ends in the image; the length then follows from it (:func:`length_to_pixel`) and the
    mask gives the sizes only (where the axis runs too near that pixel's ray, the mask
    gives the length as without it).

    ``occluders``: other parts' pixels, which every sweep's sections are measured across
    (a handle in front does not cut them short), and the final sweep sizes a section
    whose outline one of them hides on one side from the other side (sizes read so from
    the end-cap loop's sweeps moved the lengths: generated mugs' came out shorter or
    longer). The length search on the downsized mask runs without them. ``cap``: the
    profile's mask; frames whose run is the end face's chord are not measured
    (:func:`~recognition.modeling.sweep.sweep_axis`)."""
    hidden = occluders is not None

    def sweep(t: float, **final) -> SweptAxis:
        axis3 = np.array([start, start + a * t])
        return sweep_axis(axis3, union, k, ref=ref, size0=size0, half=half, occluders=occluders, cap=cap, **final)

    t_known = None if end is None else _length_to_end(union, k, start, a, ref, size0, half, end, occluders, cap)
    if t_known is not None:
        return sweep(t_known, inscribed_end=True, edges=edges, hidden_ends=hidden)
    scale_len = REFERENCE_DEPTH * max(union.shape) / k.f * 2
    t_exit = _line_exit(union, k, start, a, scale_len)
    swept = sweep(max(t_exit, 1e-3 * scale_len))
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
        swept = sweep(t_end)
    if half is None:
        # Where the rim hides the whole side, the search is told of it too: without, the
        # sections it sizes are the rim's chord and the shortest cup matches best.
        t_end = _tuned_length(union, k, start, a, ref, size0, t_end, cap if swept.behind_cap else None)
    return sweep(t_end, inscribed_end=True, edges=edges, hidden_ends=hidden)


#: Lengths tried, as multiples of the end-cap estimate, by :func:`_tuned_length`.
LENGTH_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.25, 1.4, 1.6)


#: ... on the masks at this resolution (long side, pixels).
LENGTH_SEARCH_PX = 128


def _tuned_length(
    union: np.ndarray, k: Intrinsics, start, a, ref, size0: float, t_end: float, cap: np.ndarray | None = None
) -> float:
    """The straight cylinder's length whose swept silhouette best matches the mask
    (``cap``: the end face, whose chords the candidates' sections do not measure).

    The end-cap estimate misses where the body bulges below its profile (a pot under its
    lid) or narrows to a rounded end: there the far outline is no end cap's arc. Each
    candidate is swept and scored by silhouette IoU on the masks at 128 px, so the search
    costs a few full-resolution sweeps' time (fewer frames measured worse: mugs and
    composites lose their bulges)."""
    import cv2

    scale = min(1.0, LENGTH_SEARCH_PX / max(union.shape))
    h, w = max(8, round(union.shape[0] * scale)), max(8, round(union.shape[1] * scale))
    small = cv2.resize(union.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
    small_cap = None if cap is None else cv2.resize(cap.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
    ks = Intrinsics.square(k.f * w / union.shape[1], w, h, k.cx * w / union.shape[1], k.cy * h / union.shape[0])
    best, best_iou = t_end, -1.0
    for factor in LENGTH_FACTORS:
        try:
            sw = sweep_axis(
                np.array([start, start + a * t_end * factor]), small, ks, ref=ref, size0=size0, cap=small_cap
            )
        except BadInputError:
            continue
        iou = silhouette_iou([Fitted(None, PartKind.CYLINDER, sw, ref, True, None)], ks, small)  # type: ignore[arg-type]
        if iou > best_iou + 1e-9:
            best, best_iou = t_end * factor, iou
    return best


def box_sweep(union, k, start, a, ref, length, taper, rect: Rect3D) -> SweptAxis:
    """A fitted box as a sweep: its sections scaled linearly to the fitted far end, or
    fitted frame by frame to the mask (a block that bulges) when that explains the mask
    better.

    The length is the box fit's even where the axis's far end is known (the studio's
    stroke): measured (bench_strokes, ±3 px strokes), the box fit's own far face did as
    well or better (boxes within 3%: 5 -> 4 of 20 on seed 500, 6 -> 5 on seed 700, with
    the length from the stroke's end), its axis direction, 1-5 degrees off, being what
    limits the length."""
    axis3 = np.array([start, start + a * length])
    held = SweptAxis(np.linspace(axis3[0], axis3[1], FRAMES), np.tile(a, (FRAMES, 1)), np.linspace(1.0, taper, FRAMES))
    try:
        tapered = sweep_axis(axis3, union, k, ref=ref, size0=1.0, half=(rect.height / 2, rect.width / 2))
    except BadInputError:
        return held
    # Frame by frame, a section can collapse where the mask is thin (an edge-on face);
    # a block keeps at least a quarter of its end face.
    tapered = SweptAxis(tapered.centres, tapered.tangents, np.maximum(tapered.sizes, 0.25))
    probe = [Fitted(None, PartKind.CUBOID, sw, ref, True, rect) for sw in (held, tapered)]  # type: ignore[arg-type]
    return tapered if silhouette_iou(probe[1:], k, union) > silhouette_iou(probe[:1], k, union) else held
