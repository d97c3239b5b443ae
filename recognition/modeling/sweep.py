"""Sweeping (paper §5.4): frames along the 3D axis, per-frame size fitted to the mask.

Frames are placed uniformly along the lifted 3D axis. For each frame the cross-section
(circle or rectangle, perpendicular to the axis) is projected, and its size is the one
whose projected extent across the projected axis matches the mask's extent on the same
line. Near the far end the body's outline is the end cap's arc, not the sides; there the
size follows the side frames' trend, kept inside the mask, and the end itself is placed
where the projected end cap reaches the mask's end. Sizes are then Laplacian-smoothed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics

__all__ = ["FRAMES", "SweptAxis", "laplacian_smooth", "mask_run", "section_points", "sweep_axis"]

FRAMES = 40
SMOOTH_ITERATIONS = 3
SMOOTH_WEIGHT = 0.3


@dataclass(frozen=True)
class SweptAxis:
    """A swept part in the camera frame: ``centres`` (m, 3), ``tangents`` (m, 3) and
    ``sizes`` (m,), the section's scale relative to ``sizes[0]`` (or radius in mm-units)."""

    centres: np.ndarray
    tangents: np.ndarray
    sizes: np.ndarray


def laplacian_smooth(
    values: np.ndarray, iterations: int = SMOOTH_ITERATIONS, weight: float = SMOOTH_WEIGHT
) -> np.ndarray:
    v = values.astype(float).copy()
    for _ in range(iterations):
        inner = v[1:-1] + weight * (0.5 * (v[:-2] + v[2:]) - v[1:-1])
        v[1:-1] = inner
    return v


def section_points(
    centre: np.ndarray, tangent: np.ndarray, ref: np.ndarray, half: tuple[float, float] | None, n: int = 32
) -> np.ndarray:
    """Points of a unit-size section: a circle (half None) or a rectangle of half-sizes."""
    u = ref - (ref @ tangent) * tangent
    u /= np.linalg.norm(u)
    v = np.cross(tangent, u)
    if half is None:
        t = np.linspace(0, 2 * math.pi, n, endpoint=False)
        return centre + np.outer(np.cos(t), u) + np.outer(np.sin(t), v)
    hu, hv = half
    corners = np.array([[-hu, -hv], [hu, -hv], [hu, hv], [-hu, hv]])
    return centre + corners[:, :1] * u + corners[:, 1:] * v


def mask_run(
    mask: np.ndarray, origin: np.ndarray, direction: np.ndarray, step: float = 0.5
) -> tuple[float, float] | None:
    """Extent (neg, pos) of the mask run along ``direction`` through ``origin`` (pixels)."""
    lo, hi = mask_runs(mask, np.atleast_2d(origin), np.atleast_2d(direction), step)
    return None if np.isnan(lo[0]) else (float(lo[0]), float(hi[0]))


def mask_runs(
    mask: np.ndarray, origins: np.ndarray, directions: np.ndarray, step: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mask_run` for many lines at once: (m,) ``neg`` and ``pos`` extents, NaN
    where a line's origin is off the mask (the sweep's frames, in one pass)."""
    h, w = mask.shape
    span = float(np.hypot(h, w))
    s = np.arange(-span, span, step)
    n = len(s)
    pts = origins[:, None, :] + s[None, :, None] * directions[:, None, :]
    xi, yi = np.floor(pts[..., 0]).astype(int), np.floor(pts[..., 1]).astype(int)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    inside = np.zeros(ok.shape, dtype=bool)
    inside[ok] = mask[yi[ok], xi[ok]]
    mid = n // 2
    idx = np.arange(n)
    # Start from the sample nearest the origin that is inside (the lower index on a tie,
    # as argmin takes the first).
    dist = np.where(inside, np.abs(idx - mid), n + 1)
    c = np.argmin(dist, axis=1)
    found = inside[np.arange(len(c)), c] & (np.abs(c - mid) * step <= 3)
    # The run through c: from after the last outside sample before it to before the
    # first one after it.
    outside = ~inside
    lo = np.where(outside & (idx[None, :] < c[:, None]), idx[None, :], -1).max(axis=1) + 1
    hi = np.where(outside & (idx[None, :] > c[:, None]), idx[None, :], n).min(axis=1) - 1
    neg = np.where(found, s[lo] - step / 2, np.nan)
    pos = np.where(found, s[np.clip(hi, 0, n - 1)] + step / 2, np.nan)
    return neg, pos


def _across(c2: np.ndarray, before: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit image directions across the projected axis at frames between ``before`` and
    ``after`` (indices into ``c2``), and the length of the chord they were taken from."""
    d2 = c2[after] - c2[before]
    d2n = np.linalg.norm(d2, axis=1)
    d2 = d2 / np.maximum(d2n, 1e-300)[:, None]
    return np.column_stack([-d2[:, 1], d2[:, 0]]), d2n


def _span(k: Intrinsics, outlines: np.ndarray, c2: np.ndarray, across: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of each frame's projected ``outlines`` (m, q, 3) along ``across``, from its
    projected centre ``c2``."""
    m, q, _ = outlines.shape
    proj = np.einsum("mqd,md->mq", k.project(outlines.reshape(-1, 3)).reshape(m, q, 2) - c2[:, None, :], across)
    return proj.min(axis=1), proj.max(axis=1)


def section_outlines(
    centres: np.ndarray, tangents: np.ndarray, ref: np.ndarray, half: tuple[float, float] | None, n: int = 32
) -> np.ndarray:
    """(m, k, 3) :func:`section_points` of every frame at once."""
    u = ref[None, :] - (tangents @ ref)[:, None] * tangents
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(tangents, u)
    if half is None:
        t = np.linspace(0, 2 * math.pi, n, endpoint=False)
        a, b = np.cos(t), np.sin(t)
    else:
        hu, hv = half
        a, b = np.array([-hu, hu, hu, -hu]), np.array([-hv, -hv, hv, hv])
    return centres[:, None, :] + a[None, :, None] * u[:, None, :] + b[None, :, None] * v[:, None, :]


def sweep_axis(
    axis: np.ndarray,
    mask: np.ndarray,
    k: Intrinsics,
    *,
    ref: np.ndarray,
    size0: float,
    half: tuple[float, float] | None = None,
    frames: int = FRAMES,
    hold_end: bool = True,
    inscribed_end: bool = False,
    recentre: np.ndarray | None = None,
) -> SweptAxis:
    """Fit per-frame sizes along a 3D polyline ``axis`` (p, 3) against ``mask``.

    ``ref`` orients the section (a direction not along the axis); ``size0`` is the
    section size at the first frame (the profile's radius, or 1 for rectangles scaled
    from ``half``). The first frame keeps ``size0`` (it is the fitted profile).
    ``hold_end``: sizes in the end-cap zone follow the side frames' trend
    (:func:`_hold_end`); ``inscribed_end``: and are kept inside the mask there.
    ``recentre``: the normal of the plane the axis lies in; the frame centres are then
    moved in it to the middle of the mask across the axis and smoothed, iterated with the
    sizes (:func:`recentred`).
    """
    from recognition.modeling.axis import resample

    pts = resample(axis, frames)
    if recentre is not None:
        pts = recentred(pts, mask, k, recentre, ref=ref, half=half)
    tang = np.gradient(pts, axis=0)
    norms = np.linalg.norm(tang, axis=1, keepdims=True)
    if not np.all(norms > 1e-9):
        raise BadInputError("axis", "the body's axis has no length in the image")
    tang /= norms
    sizes = np.full(frames, np.nan)
    sizes[0] = size0
    c2 = k.project(pts)
    # Every frame at once (one pass over the mask, one projection of all sections).
    idx = np.arange(frames)
    across, d2n = _across(c2, np.maximum(idx - 1, 0), np.minimum(idx + 1, frames - 1))
    neg, pos = mask_runs(mask, c2, across)
    width = pos - neg
    unit = section_outlines(pts, tang, ref, half)
    lo, hi = _span(k, unit, c2, across)
    extent = hi - lo
    good = (d2n >= 1e-9) & np.isfinite(width) & (extent > 1e-9)
    good[0] = False
    # Projected extent is nearly linear in the section size: two fixed-point steps.
    size = np.where(good, width / np.where(good, extent, 1.0), np.nan)
    scaled = pts[:, None, :] + np.nan_to_num(size)[:, None, None] * (unit - pts[:, None, :])
    lo, hi = _span(k, scaled, c2, across)
    size = size * width / np.maximum(hi - lo, 1e-9)
    sizes[good] = size[good]
    valid = np.isfinite(sizes)
    if valid.sum() < 2:
        sizes[:] = size0
    else:
        idx = np.arange(frames)
        sizes = np.interp(idx, idx[valid], sizes[valid])
    if hold_end:
        held = _hold_end(pts, tang, c2, sizes, k, ref, half)
        if inscribed_end:
            zone = held != sizes
            if zone.any():
                guess = np.where(zone, held, np.nan)[1:]
                ins = _inscribed(mask, k, pts[1:], tang[1:], ref, half, 0.5 * guess * 1.0001)
                ins = np.concatenate([[np.nan], ins])
                held = np.where(zone & np.isfinite(ins), np.minimum(held, ins), held)
        sizes = held
    sizes = laplacian_smooth(sizes)
    sizes[0] = size0
    return SweptAxis(pts, tang, np.maximum(sizes, 1e-3 * size0))


#: Re-centring (paper §5.4, the joint smoothing of centres): at most this many rounds,
#: stopping once no centre moves more than RECENTRE_STOP_PX in the image.
RECENTRE_ROUNDS = 4
RECENTRE_STOP_PX = 0.25
#: A round moves a centre at most this share of the section's half-width, and frames in
#: this last share of the axis (the end cap's zone, where the run crosses the cap) stay.
RECENTRE_MAX_SHARE = 0.25
RECENTRE_END_SHARE = 0.2
#: Frames where the projected axis turns more than this (degrees, over two frames each
#: side) are not re-centred, and the shifts are smoothed over this many frames.
RECENTRE_BEND_DEG = 12.0
RECENTRE_SIGMA = 2.0


def recentred(
    pts: np.ndarray, mask: np.ndarray, k: Intrinsics, normal: np.ndarray, *, ref: np.ndarray, half=None
) -> np.ndarray:
    """The axis points moved, in the plane through ``pts[0]`` with ``normal``, so that
    each frame's projected section sits in the middle of the mask's run across the
    projected axis; then Laplacian-smoothed, and again until they settle.

    A skeleton is the silhouette's medial axis, not the projected axis: where a tube
    turns towards the camera or tapers the two part, and a section centred on the
    skeleton is cut by the mask on one side only. The shifts are smoothed along the axis
    before they are applied, and frames at a bend are left out: there the run across the
    axis cuts the bend obliquely and its middle lies outside the tube's centre. The first
    point (the fitted profile's centre) and the end zone (the end cap's) stay."""
    from scipy.ndimage import gaussian_filter1d

    pts = pts.copy()
    n = normal / np.linalg.norm(normal)
    m = len(pts)
    last = int(round((1 - RECENTRE_END_SHARE) * (m - 1)))
    for _ in range(RECENTRE_ROUNDS):
        c2 = k.project(pts)
        tang = np.gradient(pts, axis=0)
        tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
        frames = np.array([i for i in range(1, last) if _image_turn_deg(c2, i) <= RECENTRE_BEND_DEG], dtype=int)
        delta = np.zeros(m)
        across_of = np.zeros((m, 2))
        if len(frames):
            across, d2n = _across(c2, frames - 1, frames + 1)
            neg, pos = mask_runs(mask, c2[frames], across)
            lo, hi = _span(k, section_outlines(pts[frames], tang[frames], ref, half), c2[frames], across)
            good = (d2n >= 1e-9) & np.isfinite(neg) & (hi - lo > 1e-9)
            # The section scaled to the run's width is centred where its extent's middle
            # is; under perspective that is not the projected centre.
            scale = (pos - neg) / np.where(good, hi - lo, 1.0)
            d = 0.5 * (neg + pos) - scale * 0.5 * (lo + hi)
            limit = RECENTRE_MAX_SHARE * 0.5 * (pos - neg)
            delta[frames[good]] = np.clip(d, -limit, limit)[good]
            across_of[frames[good]] = across[good]
        delta = gaussian_filter1d(delta, RECENTRE_SIGMA, mode="constant")
        delta[0] = 0.0
        delta[last:] = 0.0
        targets = c2 + delta[:, None] * across_of
        rays = k.ray(targets)
        denom = rays @ n
        ok = (np.abs(delta) > 0) & (np.abs(denom) > 1e-9)
        moved = pts.copy()
        moved[ok] = rays[ok] * (float(n @ pts[0]) / denom[ok])[:, None]
        moved[moved[:, 2] <= 0] = pts[moved[:, 2] <= 0]
        pts = laplacian_smooth(moved)
        if float(np.abs(delta).max()) < RECENTRE_STOP_PX:
            break
    return pts


def _image_turn_deg(c2: np.ndarray, i: int, reach: int = 2) -> float:
    """How far the projected axis turns (degrees) across frame ``i``."""
    a = c2[i] - c2[max(i - reach, 0)]
    b = c2[min(i + reach, len(c2) - 1)] - c2[i]
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-9 or nb < 1e-9:
        return 0.0
    return math.degrees(math.acos(float(np.clip(a @ b / (na * nb), -1.0, 1.0))))


#: Everywhere but the end, a frame's size matches its section's projected extent across
#: the projected axis to the mask's run on that line. In the end-cap zone the outline runs
#: across the axis, and ``inscribed_end`` also keeps each section's projected outline
#: inside the mask (the paper's "samples outside the mask" term). Taken everywhere, that
#: measured worse on the benchmark set (3D median 1.62% -> 2.44%): one notch in a mask
#: shrinks a whole section.
#: A projected outline sample counts as outside beyond this distance (pixels) from the
#: mask's boundary ...
INSCRIBED_SLACK_PX = 0.5
#: ... and a section is inside while at most this share of its samples are outside.
INSCRIBED_SHARE = 0.1


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """Distance (pixels) to the mask's boundary, positive outside, at pixel centres."""
    from scipy.ndimage import distance_transform_edt

    return np.where(mask, -distance_transform_edt(mask), distance_transform_edt(~mask)) + np.where(mask, 0.5, -0.5)


def _outline_offsets(centres, tangents, ref, half, n: int = 48) -> np.ndarray:
    """(m, n, 3) offsets from each centre to its unit section's outline samples."""
    out = np.empty((len(centres), n, 3))
    for i, (c, t) in enumerate(zip(centres, tangents)):
        if half is None:
            out[i] = section_points(c, t, ref, None, n) - c
        else:
            corners = section_points(c, t, ref, half) - c
            w = np.linspace(0, 1, n // 4, endpoint=False)[:, None]
            out[i] = np.concatenate([p + w * (q - p) for p, q in zip(corners, np.roll(corners, -1, axis=0))])
    return out


def _inscribed(
    mask, k: Intrinsics, centres, tangents, ref, half, guess: np.ndarray, iterations: int = 14
) -> np.ndarray:
    """Per frame, the largest section size whose projected outline lies inside the mask
    (bisection on all frames at once, up to twice the width estimate ``guess``); NaN where
    the frame's centre is off the mask or there is no estimate."""
    from scipy.ndimage import map_coordinates

    sdf = _signed_distance(mask)
    off = _outline_offsets(centres, tangents, ref, half)
    hi = np.where(np.isfinite(guess), 2.0 * guess, np.nan)
    lo = np.zeros_like(hi)

    def inside(s: np.ndarray) -> np.ndarray:
        p = centres[:, None, :] + s[:, None, None] * off
        z = np.maximum(p[..., 2], 1e-9)
        x, y = k.f * p[..., 0] / z + k.cx - 0.5, k.f * p[..., 1] / z + k.cy - 0.5
        d = map_coordinates(sdf, [y.ravel(), x.ravel()], order=1, mode="nearest").reshape(x.shape)
        return (d > INSCRIBED_SLACK_PX).mean(axis=1) <= INSCRIBED_SHARE

    ok = np.isfinite(hi)
    hi_safe = np.where(ok, hi, 0.0)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi_safe)
        good = inside(mid)
        lo = np.where(good, mid, lo)
        hi_safe = np.where(good, hi_safe, mid)
    out = np.where(ok & (lo > 1e-3 * np.nanmax(np.where(ok, hi, 0.0), initial=1.0)), lo, np.nan)
    return out


def _hold_end(pts, tang, c2, sizes, k, ref, half) -> np.ndarray:
    """Near the end the mask's outline is the end cap's arc, not the sides: there the
    size follows the trend of the last side frames (a line fitted to them), so a tapered
    body keeps tapering into its end."""
    end = len(pts) - 1
    d2 = c2[end] - c2[end - 1]
    if np.linalg.norm(d2) < 1e-9:
        return sizes
    d2 /= np.linalg.norm(d2)
    sec = k.project(pts[end] + sizes[end] * (section_points(pts[end], tang[end], ref, half) - pts[end]))
    depth = float(((sec - c2[end]) @ d2).max())
    along = (c2 - c2[end]) @ d2
    zone = along > -depth
    if zone.all():
        return sizes
    side = np.flatnonzero(~zone)
    fit = side[-min(8, len(side)) :]
    out = sizes.copy()
    if len(fit) >= 3:
        slope, icpt = np.polyfit(along[fit], sizes[fit], 1)
        out[zone] = np.maximum(slope * along[zone] + icpt, 0.3 * sizes[side[-1]])
    else:
        out[zone] = sizes[side[-1]]
    return out
