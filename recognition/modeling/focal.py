"""The focal length when neither the user nor EXIF gives it (docs/modeling.md item 8): the
likeliest FoV by the outlines of the straight boxes, the far rims of the round bodies seen
with their profile and the profiles of two round bodies on one axis, else a rectangle's
vanishing points where they are finite, else a typical camera's.

**The box's outline** (:func:`box_focal`). A box's edges run to its end face's vanishing
points, its far end's as well as its near end's, so the box fitted at each trial FoV
(:func:`recognition.modeling.box_fit.box_residuals_across`) fits its outline best near the
true one: the vanishing points' cue with more of the box behind it than four corners.

**The far rim** (two parallel circles, beyond the paper, whose E_f is flat near the image
centre). A round body's profile and its far end are circles on one axis. At a trial focal
length the profile's ellipse fixes the axis in 3D; the far end is then a circle on that
axis whose place along it and radius are free, and only its tilt to the ray is fixed. The
ray to the far end differs from the ray to the profile by about their image distance over
the focal length, so at the wrong focal length the far rim's half ellipse is too round or
too flat for the outline. Each FoV's fit residual over the outline's far arc is turned into
a log-likelihood, summed over the photo's bodies, with a prior about the typical camera.
A taper cannot absorb this (it changes the far rim's size, not its tilt), but a far end
seen only as a short arc (a cup narrowing downwards, seen steeply from above) fits a range
of tilts; see docs/modeling.md for what it measures and where it falls short.
"""

from __future__ import annotations

import math

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance, MaskSet
from recognition.modeling.body import CURVED_UNSURE, tube_end_face
from recognition.modeling.box_fit import box_residuals_across
from recognition.modeling.profile_fit import (
    REFERENCE_DEPTH,
    Circle3D,
    Ellipse,
    circle_conic,
    conic_distance,
    crack_points,
    fit_ellipse,
    fit_quad,
    focal_from_quad,
)

#: A focal length from a rectangle's vanishing points is believed within this vertical FoV.
FOV_RANGE_DEG = (20.0, 80.0)

#: Focal length over the image's long side when the image cannot tell it: COLMAP's default
#: for unknown intrinsics (a long-side FoV of 45 degrees).
DEFAULT_FOCAL_PER_SIDE = 1.2

#: The far rims and the boxes are compared at vertical FoVs across :data:`FOV_RANGE_DEG` in these steps.
FOV_STEP_DEG = 2.0
#: Outline points this near another part's mask or the photo's border are not the far
#: rim's (what hides it, or a cut), nor are those this near the profile's own ellipse
#: (seen steeply, a cup's outline below its rim is the rim).
RIM_FREE_PX = 2
RIM_CAP_PX = 1.5
#: A far arc is fitted to outline points within this distance of its ellipse, after a
#: robust first fit; fewer than :data:`RIM_MIN_POINTS` of them and the rim is not read.
RIM_ON_PX = 2.0
RIM_MIN_POINTS = 10
#: A body's rim is read where it was fitted at this share of the FoVs at least.
RIM_MIN_FITTED = 0.9
#: The log-likelihood of a FoV: each point's residual over this effective noise (pixels;
#: the rim's own shape error as much as the mask's), and the prior's spread of the log
#: focal length about the typical camera's. Chosen on development sets (docs/modeling.md).
RIM_SIGMA_PX = 0.8
PRIOR_LOG_SPREAD = 0.35
#: A box's squared outline residuals (crop pixels squared, summed as
#: :func:`recognition.modeling.box_fit.box_residuals_across` gives them) to a negative
#: log-likelihood. Chosen on development sets (docs/modeling.md).
BOX_LL_WEIGHT = 100.0
#: A box is not fitted at FoVs beyond one whose negative log-likelihood exceeds the
#: least by this much (their likelihood is negligible).
BOX_GIVE_UP = 30.0
#: Two round profiles are read as the ends of one axis (a lamp's shade and base) where the
#: line through their ellipses' centres runs within this angle of each one's minor axis;
#: an ellipse rounder than :data:`COAXIAL_ROUND` (b/a) has no minor axis to ask.
COAXIAL_ALIGN_DEG = 10.0
COAXIAL_ROUND = 0.9
#: ... and where each profile's outline is free of the other parts at least for this share:
#: a profile that another part hides for the most part (a base under its shade) is its
#: near arc, which fits a range of circles (the three such pairs of the development lamps
#: were 15%, 65% and 200% off alone; with the far rims and the prior, the lamps' estimates
#: came out the same with and without this rule).
COAXIAL_SEEN = 0.5
#: ... and where, at the best FoV, the two circles fit their outline points within this
#: RMS (pixels): twice the RMS of an outline traced on pixel edges (1/sqrt(12) px) about
#: the true curve. Two profiles that no pair of coaxial circles explains (0.9 px) are
#: not of one axis, whatever FoV fits them least badly.
COAXIAL_FIT_PX = 2.0 / math.sqrt(12.0)


def estimate_focal(
    masks: MaskSet,
    labels,
    cx: float,
    cy: float,
    curved: dict[str, float] | None = None,
    rims: bool = True,
    boxes: bool = True,
) -> float:
    """Focal length (pixels, at the masks' resolution) for masks with no camera given.

    The likeliest over trial FoVs (:func:`_likeliest`) of what the straight bodies seen
    with their profile say: a box's whole outline (:func:`box_focal`; ``boxes``), a
    round body's far rim (:func:`rim_focal`; ``rims``) and two round bodies' profiles on
    one axis (:func:`coaxial_focal`; ``rims``). ``curved``: body name -> the
    trajectory classifier's probability that its axis is curved (None: every body counts).
    Where neither is read, a rectangle's vanishing points (a bent bar's end face); with
    ``boxes`` off, as before the boxes' outlines, those come first. Otherwise
    it is COLMAP's default for a camera with unknown intrinsics, 1.2 x the image's long
    side (a long-side FoV of 45 degrees). Measured and not used (docs/modeling.md, item 8):

    - the FoV whose fitted model best matches the masks' silhouette: over 20-80 degrees
      the silhouette IoU changes, by 0.075 in the median scene, but not in step with the
      truth. Its best FoV has a median focal error of 43% where the default has 25%, on
      the 58 benchmark scenes without a rectangle (``python bench/bench_focal_cue.py``);
    - the far rim read as a free half ellipse (it fits too loosely; :func:`rim_focal`
      fits it as a circle on the profile's axis instead), and the paper's E_f, the
      projected normal against the body's image axis (flat, so unobservable, for objects
      near the image centre: flat on 16 of 16 test scenes);
    - a box's own fit with the focal length a tenth parameter: its median error was
      below the vanishing points' but its tail far longer (boxes flat in the focal length
      wander off); the continuation over trial FoVs of :func:`box_focal` keeps both short.
    """
    if not boxes:  # as before the boxes' outlines: the end faces' vanishing points first
        vanishing = _vanishing_focal(masks, labels, cx, cy)
        if vanishing is not None:
            return vanishing
    fovs, cameras = _trial_cameras(masks, cx, cy)
    terms = (_box_terms(masks, labels, curved, cameras) if boxes else []) + (
        _rim_terms(masks, labels, curved, cameras) + _coaxial_terms(masks, labels, curved, cameras) if rims else []
    )
    if terms:
        return _likeliest(masks, fovs, cameras, terms)
    vanishing = _vanishing_focal(masks, labels, cx, cy) if boxes else None  # without boxes: none, seen above
    return vanishing if vanishing is not None else DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height)


def _vanishing_focal(masks: MaskSet, labels, cx: float, cy: float) -> float | None:
    """The median focal length the rectangle profiles' vanishing points give, where any do."""
    rect_f = []
    for body in masks.bodies:
        for p in labels.profiles_of[body.name]:
            if not p.cls.is_cylinder:
                try:
                    f = _quad_focal(fit_quad(p.mask, p.source), cx, cy, masks.height)
                except BadInputError:
                    f = None
                if f is not None:
                    rect_f.append(f)
    return float(np.median(rect_f)) if rect_f else None


def _quad_focal(quad: np.ndarray, cx: float, cy: float, height: int) -> float | None:
    """The focal length a rectangle profile's quadrilateral's vanishing points give, where
    it is within :data:`FOV_RANGE_DEG`."""
    f = focal_from_quad(quad, cx, cy)
    if f is None:
        return None
    fov = 2 * math.degrees(math.atan(0.5 * height / f))
    return f if FOV_RANGE_DEG[0] <= fov <= FOV_RANGE_DEG[1] else None


def _trial_cameras(masks: MaskSet, cx: float, cy: float) -> tuple[np.ndarray, list[Intrinsics]]:
    """The vertical FoVs across :data:`FOV_RANGE_DEG` in steps of :data:`FOV_STEP_DEG`,
    and their cameras."""
    fovs = np.arange(FOV_RANGE_DEG[0], FOV_RANGE_DEG[1] + 1e-9, FOV_STEP_DEG)
    cameras = [
        Intrinsics.square(0.5 * masks.height / math.tan(math.radians(fov) / 2), masks.width, masks.height, cx, cy)
        for fov in fovs
    ]
    return fovs, cameras


def _likeliest(masks: MaskSet, fovs: np.ndarray, cameras: list[Intrinsics], terms: list[np.ndarray]) -> float:
    """The focal length (pixels) at which the bodies' negative log-likelihoods ``terms``
    (one per body, over ``cameras``) and the prior about the typical camera sum least, a
    parabola refining the best FoV."""
    focals = np.array([k.f for k in cameras])
    typical = DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height)
    total = np.sum(terms, axis=0) + np.log(focals / typical) ** 2 / (2 * PRIOR_LOG_SPREAD**2)
    return 0.5 * masks.height / math.tan(math.radians(_parabola_min(fovs, total)) / 2)


def _cue_focal(terms_of, masks: MaskSet, labels, curved, cx: float | None, cy: float | None) -> float | None:
    """The likeliest focal length by one kind of cue alone (``terms_of``: :func:`_box_terms`
    or :func:`_rim_terms`), the principal point the image centre unless given; None where
    no body gives a term."""
    fovs, cameras = _trial_cameras(masks, masks.width / 2 if cx is None else cx, masks.height / 2 if cy is None else cy)
    terms = terms_of(masks, labels, curved, cameras)
    return _likeliest(masks, fovs, cameras, terms) if terms else None


def _straight(body: Instance, curved: dict[str, float] | None) -> bool:
    """Whether the trajectory classifier (where there is one) calls the body straight."""
    return curved is None or curved.get(body.name, 0.0) < CURVED_UNSURE[0]


def box_focal(
    masks: MaskSet, labels, curved: dict[str, float] | None = None, cx: float | None = None, cy: float | None = None
) -> float | None:
    """The focal length (pixels) the photo's straight boxes seen with their end face agree
    on, with the typical camera's as a weak prior; None where no box could be fitted.

    At each trial FoV the box is fitted to its face's and body's masks as the modeling
    stage fits it (:func:`recognition.modeling.box_fit.fit_box`), carried from one FoV to
    the next (:func:`recognition.modeling.box_fit.box_residuals_across`), and its
    squared outline residuals, times :data:`BOX_LL_WEIGHT`, are the negative
    log-likelihood. A box's edges run to its faces' vanishing points, and its far end's
    to the same ones as its near end's: the outline holds the vanishing points' cue with
    more of the box behind it than the end face's four corners."""
    return _cue_focal(_box_terms, masks, labels, curved, cx, cy)


def _box_terms(masks: MaskSet, labels, curved: dict[str, float] | None, cameras: list[Intrinsics]) -> list[np.ndarray]:
    """Each straight box's negative log-likelihood over ``cameras`` (:func:`box_focal`),
    carried from the camera nearest its end face's vanishing-point focal length (or the
    typical camera's)."""
    focals = np.array([k.f for k in cameras])
    k0 = cameras[0]
    typical = DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height)
    terms = []
    for body in masks.bodies:
        profiles = [p for p in labels.profiles_of[body.name] if not p.cls.is_cylinder]
        if body.cls.is_cylinder or not profiles or not _straight(body, curved):
            continue
        p = profiles[0]
        try:
            quad = fit_quad(p.mask, p.source)
            f0 = _quad_focal(quad, k0.cx, k0.cy, masks.height) or typical
            res = box_residuals_across(
                quad,
                p.mask,
                body.mask | p.mask,
                cameras,
                int(np.argmin(np.abs(focals - f0))),
                BOX_GIVE_UP / BOX_LL_WEIGHT,
            )
        except BadInputError:
            continue
        if int(np.argmin(res)) in (0, len(res) - 1):
            # Least at an end of the range: the taper stands in for the perspective (a
            # frustum seen nearly head-on), and the outline does not tell the focal length.
            continue
        terms.append(BOX_LL_WEIGHT * (res - res.min()))
    return terms


def rim_focal(
    masks: MaskSet, labels, curved: dict[str, float] | None = None, cx: float | None = None, cy: float | None = None
) -> float | None:
    """The focal length (pixels) the far rims of the photo's round bodies agree on, with the
    typical camera's as a weak prior; None where no body's far rim could be read.
    ``cx``, ``cy``: the principal point (default: the image centre).

    A body counts when it is round, has a round profile, and is straight by the trajectory
    classifier (``curved[name]`` under the lower end of its unsure band; a bent tube's far
    end is on no line with its profile). The FoVs are tried in steps of
    :data:`FOV_STEP_DEG`, and a parabola through the likeliest and its neighbours
    refines it. (Trying every other step first, then about the likeliest, halves the
    time and moved generated cups' median focal error from 7.7% to 9.5%.)"""
    return _cue_focal(_rim_terms, masks, labels, curved, cx, cy)


def _round_ends(masks: MaskSet, labels, curved: dict[str, float] | None) -> list[tuple[Instance, Instance, Ellipse]]:
    """The straight round bodies seen with a round profile: each body, its profile and the
    profile's ellipse (bodies whose profile fits none are left out). The far rims and the
    coaxial pairs read these."""
    ends = []
    for body in masks.bodies:
        profiles = [p for p in labels.profiles_of[body.name] if p.cls.is_cylinder]
        if not body.cls.is_cylinder or not profiles or not _straight(body, curved):
            continue
        try:
            ends.append((body, profiles[0], fit_ellipse(profiles[0].mask, profiles[0].source)))
        except BadInputError:
            continue
    return ends


def _rim_terms(masks: MaskSet, labels, curved: dict[str, float] | None, cameras: list[Intrinsics]) -> list[np.ndarray]:
    """Each straight round body's far-rim negative log-likelihood over ``cameras``."""
    terms = []
    for body, profile, cap in _round_ends(masks, labels, curved):
        ll = _rim_log_likelihood(masks, body, profile, cap, cameras)
        if ll is not None:
            terms.append(ll)
    return terms


def _rim_log_likelihood(
    masks: MaskSet, body: Instance, profile: Instance, cap: Ellipse, cameras: list[Intrinsics]
) -> np.ndarray | None:
    """How much less likely each camera's focal length is than the best (its negative log, up to
    a constant): the far arc's squared residuals over :data:`RIM_SIGMA_PX` squared, from
    the fit with the least (:func:`_far_rim`); None where the arc is not read at
    :data:`RIM_MIN_FITTED` of them. ``cap``: the profile's ellipse."""
    union = body.mask | profile.mask
    outline = crack_points(union)
    free = _free_points(masks, body, profile, outline) & (np.abs(conic_distance(cap.conic, outline)) > RIM_CAP_PX)
    fits: list[tuple[float, int] | None] = []
    for k in cameras:
        try:
            fits.append(_far_rim(k, tube_end_face(profile, union, k, cap), outline, free))
        except (BadInputError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            fits.append(None)
    return _fits_log_likelihood(fits)


def _fits_log_likelihood(fits: list[tuple[float, int] | None]) -> np.ndarray | None:
    """Per camera, the negative log-likelihood (up to a constant) of outline fits given as
    (RMS residual in pixels, number of points), or None where a camera's fit failed (it
    gets the worst RMS): the best fit's points' squared residuals over
    :data:`RIM_SIGMA_PX` squared; None where under :data:`RIM_MIN_FITTED` of them were fitted."""
    done = [r for r in fits if r is not None]
    if len(done) < RIM_MIN_FITTED * len(fits):
        return None
    worst = max(r[0] for r in done)
    rms = np.array([worst if r is None else r[0] for r in fits])
    n = min(done)[1]  # the points of the best fit
    return n * (rms**2 - rms.min() ** 2) / RIM_SIGMA_PX**2


def _free_points(masks: MaskSet, body: Instance, profile: Instance, outline: np.ndarray) -> np.ndarray:
    """Which outline points may be the far rim's: not within :data:`RIM_FREE_PX` of
    another part's mask nor of the photo's border (either pixel beside a crack counts)."""
    from scipy.ndimage import binary_dilation

    others = masks.union([i for i in masks.instances if i.name not in (body.name, profile.name)])
    near = binary_dilation(others, iterations=RIM_FREE_PX) if others.any() else others
    h, w = near.shape
    x0 = np.clip(np.floor(outline[:, 0] - 0.5).astype(int), 0, w - 1)
    x1 = np.clip(np.floor(outline[:, 0]).astype(int), 0, w - 1)
    y0 = np.clip(np.floor(outline[:, 1] - 0.5).astype(int), 0, h - 1)
    y1 = np.clip(np.floor(outline[:, 1]).astype(int), 0, h - 1)
    free = ~(near[y0, x0] | near[y1, x1])
    inside = (outline[:, 0] > RIM_FREE_PX) & (outline[:, 0] < w - RIM_FREE_PX)
    return free & inside & (outline[:, 1] > RIM_FREE_PX) & (outline[:, 1] < h - RIM_FREE_PX)


def _far_rim(k: Intrinsics, circle: Circle3D, outline: np.ndarray, free: np.ndarray) -> tuple[float, int] | None:
    """The far end at focal ``k``: the circle on the profile ``circle``'s axis, normal to
    it, whose place along the axis and radius best fit the outline's far arc (the
    ``free`` outline points beyond its projected centre, then those on it within
    :data:`RIM_ON_PX`, three rounds). Its RMS residual (pixels, each capped at 3) and the
    number of points; None where too few are left, where the end's tip is hidden, or
    where the arc fitted reaches less than a quarter of the end's width to either side of
    the tip (a side line's stretch fits many ellipses)."""
    a = -circle.normal  # into the body
    p0, p1 = k.project(np.array([circle.centre, circle.centre + a * circle.radius]))
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    across = np.array([-d[1], d[0]])
    along = (outline - p0) @ d
    i_tip = int(np.argmax(along))
    if not free[i_tip]:
        return None  # the end itself is hidden: what shows beyond is not its rim
    tip = float(along[i_tip])
    width = max(float(np.ptp(outline[along > tip - 6] @ across)), 4.0)  # the end's width
    # Start where the axis projects a third of a width inside the tip, as wide as the end.
    ts = np.linspace(0, 50 * circle.radius, 2000)
    ts_along = (k.project(circle.centre + np.outer(ts, a)) - p0) @ d
    i0 = int(np.argmin(np.abs(ts_along - (tip - 0.3 * width))))
    size0 = 0.5 * width * float((circle.centre + ts[i0] * a)[2]) / k.f

    def residuals(x: np.ndarray, pts: np.ndarray) -> np.ndarray:
        return conic_distance(circle_conic(k, circle.centre + x[0] * a, a, size0 * math.exp(x[1])), pts)

    x = np.array([ts[i0], 0.0])
    sel = outline[(along > ts_along[i0] - 0.1 * width) & free]
    for _ in range(3):
        if len(sel) < RIM_MIN_POINTS:
            return None
        x = _robust_gauss_newton(residuals, x, np.array([circle.radius, 0.1]), sel)
        centre2 = k.project((circle.centre + x[0] * a)[None])[0]
        beyond = outline[(along > float((centre2 - p0) @ d)) & free]
        if len(beyond) < RIM_MIN_POINTS:
            return None
        on = np.abs(residuals(x, beyond)) < RIM_ON_PX
        sel = beyond[on] if on.sum() > RIM_MIN_POINTS else beyond
    sides = (sel - outline[i_tip]) @ across
    if sides.min() > -0.25 * width or sides.max() < 0.25 * width:
        return None  # the arc is seen on one side of its tip only
    r = np.minimum(np.abs(residuals(x, sel)), 3.0)
    return float(np.sqrt(np.mean(r**2))), len(sel)


def coaxial_focal(
    masks: MaskSet, labels, curved: dict[str, float] | None = None, cx: float | None = None, cy: float | None = None
) -> float | None:
    """The focal length (pixels) at which the profiles of the photo's coaxial round bodies
    (a lamp's shade and base, seen with their tops) are best explained as circles on one
    axis, with the typical camera's as a weak prior; None where no such pair is seen.

    Two coaxial circles' images fix the focal length where the principal point is known
    (Colombo, Comanducci and Del Bimbo, "Camera calibration with two arbitrary coaxial
    circles", ECCV 2006): at the wrong focal length no one normal, with both centres on
    one line along it, gives both ellipses. Each profile alone allows any focal length.
    The pair counts where the line through its ellipses' centres runs along both minor
    axes (:data:`COAXIAL_ALIGN_DEG`), as a stack's does; both bodies must be round,
    straight by the classifier, and show their profile. At each trial FoV the two circles
    (one normal, the second centre on the first's axis, two radii) are fitted to the
    profiles' outline points that no other part hides (:func:`_coaxial_fit`), and the
    residuals make a negative log-likelihood as the far rim's do. Unlike a far rim's
    half-seen arc, both whole ellipses are seen, and their distance apart (a stack's
    height) is the baseline."""
    return _cue_focal(_coaxial_terms, masks, labels, curved, cx, cy)


def _coaxial_terms(
    masks: MaskSet, labels, curved: dict[str, float] | None, cameras: list[Intrinsics]
) -> list[np.ndarray]:
    """Each coaxial pair's negative log-likelihood over ``cameras`` (:func:`coaxial_focal`)."""
    ends = _round_ends(masks, labels, curved)
    terms = []
    for i, (b1, p1, e1) in enumerate(ends):
        for b2, p2, e2 in ends[i + 1 :]:
            if not _on_one_axis(e1, e2):
                continue
            pts, seen = [], []
            for b, p in ((b1, p1), (b2, p2)):
                outline = crack_points(p.mask)
                free = _free_points(masks, b, p, outline)
                pts.append(outline[free])
                seen.append(float(free.mean()))
            if min(len(q) for q in pts) < RIM_MIN_POINTS or min(seen) < COAXIAL_SEEN:
                continue
            fits = _coaxial_fits(cameras, (p1, b1.mask | p1.mask, e1), (p2, b2.mask | p2.mask, e2), pts)
            ll = _fits_log_likelihood(fits)
            if ll is not None and min(f[0] for f in fits if f is not None) <= COAXIAL_FIT_PX:
                terms.append(ll)
    return terms


def _on_one_axis(e1: Ellipse, e2: Ellipse) -> bool:
    """Whether the line through the two ellipses' centres runs along both minor axes
    (within :data:`COAXIAL_ALIGN_DEG`), as two coaxial circles' images do; the centres
    must lie apart by more than the ellipses' mean minor semi-axis."""
    d = e2.centre - e1.centre
    if np.linalg.norm(d) <= 0.5 * (e1.b + e2.b):
        return False
    d = d / np.linalg.norm(d)
    for e in (e1, e2):
        minor = np.array([-math.sin(e.angle), math.cos(e.angle)])
        if e.b / e.a < COAXIAL_ROUND and abs(float(d @ minor)) < math.cos(math.radians(COAXIAL_ALIGN_DEG)):
            return False
    return True


def _coaxial_fits(cameras: list[Intrinsics], end1, end2, pts: list[np.ndarray]) -> list[tuple[float, int] | None]:
    """The coaxial pair's fit (:func:`_coaxial_fit`) at each camera, started from the two
    profiles' own circles there; None where it fails. (Also starting each camera from
    its neighbour's fit, as the boxes are carried, never gave a smaller residual on the
    development lamps.)"""
    (p1, u1, e1), (p2, u2, e2) = end1, end2
    fits: list[tuple[float, int] | None] = []
    for k in cameras:
        try:
            start = _coaxial_start(k, tube_end_face(p1, u1, k, e1), tube_end_face(p2, u2, k, e2))
            fits.append(_coaxial_fit(k, start, pts))
        except (BadInputError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            fits.append(None)
    return fits


def _coaxial_start(k: Intrinsics, c1: Circle3D, c2: Circle3D) -> np.ndarray:
    """The pair's parameters (:func:`_coaxial_circles`) from each profile's own circle at
    ``k`` (each at the reference depth, so at its own scale): the mean normal, and the
    second circle scaled about the camera so that its centre comes nearest the first's
    axis."""
    n = c1.normal + (c2.normal if c2.normal @ c1.normal > 0 else -c2.normal)
    n = n / np.linalg.norm(n)
    # c1 + t n = s c2, in least squares: the second circle scaled to the first's axis.
    (t, s), *_ = np.linalg.lstsq(np.column_stack([n, -c2.centre]), -c1.centre, rcond=None)
    z = c1.centre[2]
    return np.concatenate(
        [n, k.project(c1.centre[None])[0], [k.f * c1.radius / z, k.f * t / z, k.f * s * c2.radius / z]]
    )


def _coaxial_circles(k: Intrinsics, x: np.ndarray) -> tuple[Circle3D, Circle3D]:
    """The pair's two circles from its parameters ``x``: the unit normal (3), the first
    centre's pixel (2), and at the reference depth, in pixels (times depth over focal),
    the first radius, the second centre's distance along the normal and the second radius."""
    n = x[:3] / np.linalg.norm(x[:3])
    scale = REFERENCE_DEPTH / k.f
    c1 = REFERENCE_DEPTH * k.ray(x[3:5][None])[0]
    return Circle3D(c1, n, x[5] * scale), Circle3D(c1 + x[6] * scale * n, n, x[7] * scale)


def _coaxial_fit(k: Intrinsics, x: np.ndarray, pts: list[np.ndarray]) -> tuple[float, int]:
    """The coaxial pair fitted at ``k`` from parameters ``x`` (:func:`_coaxial_circles`)
    to the two profiles' outline points ``pts``: its RMS residual (pixels, each capped at
    3) and the number of points."""
    n0 = x[:3] / np.linalg.norm(x[:3])
    t1 = np.cross(n0, [1.0, 0.0, 0.0] if abs(n0[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 = t1 / np.linalg.norm(t1)
    t2 = np.cross(n0, t1)
    m = len(pts[0])

    def params(d: np.ndarray) -> np.ndarray:  # the normal turned in its tangent plane, sizes in log
        return np.concatenate(
            [n0 + d[0] * t1 + d[1] * t2, x[3:5] + d[2:4], [x[5] * math.exp(d[4]), x[6] + d[5], x[7] * math.exp(d[6])]]
        )

    def residuals(d: np.ndarray, p: np.ndarray) -> np.ndarray:
        a, b = _coaxial_circles(k, params(d))
        return np.concatenate(
            [
                conic_distance(circle_conic(k, a.centre, a.normal, a.radius), p[:m]),
                conic_distance(circle_conic(k, b.centre, b.normal, b.radius), p[m:]),
            ]
        )

    both = np.vstack(pts)
    step = np.array([0.02, 0.02, 0.5, 0.5, 0.02, 0.02 * abs(x[6]) + 0.5, 0.02])
    with np.errstate(over="ignore", invalid="ignore"):  # a trial step that overflows is halved
        d = _robust_gauss_newton(residuals, np.zeros(7), step, both, iterations=10)
        rms = float(np.sqrt(np.mean(np.minimum(np.abs(residuals(d, both)), 3.0) ** 2)))
    if not math.isfinite(rms):
        raise ArithmeticError("the coaxial circles ran off")
    return rms, len(both)


def _robust_gauss_newton(fun, x: np.ndarray, scale: np.ndarray, pts: np.ndarray, iterations: int = 8) -> np.ndarray:
    """A small least-squares fit of residuals ``fun(x, pts)`` (pixels) with the soft-L1 loss
    (each residual weighted by 1 / sqrt(1 + r^2), so that a stray point counts little),
    forward-difference Jacobians at ``scale``-sized steps and step halving; for two
    parameters this is several times faster than a general solver, whose set-up
    dominates at this size."""

    def cost(r: np.ndarray) -> float:
        return float(np.sum(np.sqrt(1.0 + r * r) - 1.0))

    r = fun(x, pts)
    for _ in range(iterations):
        h = 1e-5 * scale
        jac = np.column_stack([(fun(x + h[i] * np.eye(len(x))[i], pts) - r) / h[i] for i in range(len(x))])
        w = 1.0 / np.sqrt(1.0 + r * r)
        jtj = (jac * w[:, None]).T @ jac
        step = -np.linalg.solve(jtj + 1e-9 * np.trace(jtj) * np.eye(len(x)), (jac * w[:, None]).T @ r)
        for _ in range(6):  # halve a step that does not lower the cost
            r_new = fun(x + step, pts)
            if cost(r_new) <= cost(r):
                break
            step = step / 2
        else:
            return x
        x, r = x + step, r_new
        if np.all(np.abs(step) < 1e-3 * scale):  # a thousandth of a radius: far under a pixel
            break
    return x


def _parabola_min(x: np.ndarray, y: np.ndarray) -> float:
    """The least of ``y`` over the evenly spaced ``x``, refined by the parabola through it
    and its neighbours where it is inside."""
    i = int(np.argmin(y))
    if 0 < i < len(y) - 1:
        den = y[i - 1] - 2 * y[i] + y[i + 1]
        if den > 0:
            return float(x[i] + 0.5 * (y[i - 1] - y[i + 1]) / den * (x[1] - x[0]))
    return float(x[i])
