"""Sweeping (paper §5.4): frames along the 3D axis, per-frame size fitted to the mask.

Frames are placed uniformly along the lifted 3D axis. For each frame the cross-section
(circle or rectangle, perpendicular to the axis) is projected, and its size is the one
whose projected extent across the projected axis matches the mask's extent on the same
line. Given the photo's edge map, the ends of that run are first moved towards the
edges near them (:func:`edge_runs`, the paper's edge term). Near the far end the body's
outline is the end cap's arc, not the sides; there the size follows the side frames'
trend, kept inside the mask, and the end itself is placed where the projected end cap
reaches the mask's end. Sizes are then Laplacian-smoothed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics

__all__ = [
    "FRAMES",
    "SweptAxis",
    "edge_runs",
    "laplacian_smooth",
    "mask_run",
    "section_points",
    "sweep_axis",
]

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
    #: Every frame past the first was behind the end face it starts from, and was sized
    #: as the largest section inside the mask (:func:`_behind_cap`).
    behind_cap: bool = False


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


#: A line's origin counts as on the mask (with occluders: as between its samples) within
#: this many pixels of it.
RUN_ORIGIN_PX = 3.0


def _line_samples(mask: np.ndarray, origins: np.ndarray, directions: np.ndarray, step: float):
    """Samples every ``step`` pixels along each line, over the photo's diagonal both
    ways: their offsets (n,), and per line (m, n) whether each lies in the photo, its
    pixel (x, y) and whether it is on ``mask``."""
    h, w = mask.shape
    span = float(np.hypot(h, w))
    s = np.arange(-span, span, step)
    pts = origins[:, None, :] + s[None, :, None] * directions[:, None, :]
    xi, yi = np.floor(pts[..., 0]).astype(int), np.floor(pts[..., 1]).astype(int)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    on = np.zeros(ok.shape, dtype=bool)
    on[ok] = mask[yi[ok], xi[ok]]
    return s, ok, xi, yi, on


def mask_runs(
    mask: np.ndarray, origins: np.ndarray, directions: np.ndarray, step: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mask_run` for many lines at once: (m,) ``neg`` and ``pos`` extents, NaN
    where a line's origin is off the mask (the sweep's frames, in one pass)."""
    s, _, _, _, inside = _line_samples(mask, origins, directions, step)
    n = len(s)
    _, lo, hi, found = _run_near_origin(inside, step)
    neg = np.where(found, s[lo] - step / 2, np.nan)
    pos = np.where(found, s[np.clip(hi, 0, n - 1)] + step / 2, np.nan)
    return neg, pos


def _run_near_origin(inside: np.ndarray, step: float):
    """Per line (m, n samples, the origin at the middle one): the inside sample nearest
    the origin ``c`` (the lower index on a tie, as argmin takes the first), the first
    and last indices ``lo``, ``hi`` of the run of inside samples through it, and whether
    ``c`` lies within :data:`RUN_ORIGIN_PX` of the origin."""
    n = inside.shape[1]
    mid = n // 2
    idx = np.arange(n)
    dist = np.where(inside, np.abs(idx - mid), n + 1)
    c = np.argmin(dist, axis=1)
    found = inside[np.arange(len(c)), c] & (np.abs(c - mid) * step <= RUN_ORIGIN_PX)
    # From after the last outside sample before c to before the first one after it.
    outside = ~inside
    lo = np.where(outside & (idx[None, :] < c[:, None]), idx[None, :], -1).max(axis=1) + 1
    hi = np.where(outside & (idx[None, :] > c[:, None]), idx[None, :], n).min(axis=1) - 1
    return c, lo, hi, found


def visible_runs(
    mask: np.ndarray, occluders: np.ndarray, origins: np.ndarray, directions: np.ndarray, step: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mask_runs` where other parts may hide the mask's part: (m,) ``neg``, ``pos``
    and whether each end is hidden.

    A part in front (a mug's handle across its body) cuts the mask's run in two, and one
    across the part's outline hides where that outline is. So the run goes on across the
    ``occluders`` (other parts' pixels) and ends at the last samples on ``mask`` itself,
    and an end is *hidden* where an occluder or the photo's border lies just beyond it:
    it tells only that the outline is no nearer. A line whose origin lies on an occluder
    counts where ``mask`` lies on both sides of it; NaN elsewhere, as in
    :func:`mask_runs`."""
    s, ok, xi, yi, own = _line_samples(mask, origins, directions, step)
    n = len(s)
    cover = own.copy()
    cover[ok] |= occluders[yi[ok], xi[ok]]
    mid = n // 2
    idx = np.arange(n)
    near = RUN_ORIGIN_PX / step
    # The run of covered samples through the origin, trimmed to the mask's own.
    c, lo, hi, found = _run_near_origin(cover, step)
    rows = np.arange(len(c))
    on = own & (idx[None, :] >= lo[:, None]) & (idx[None, :] <= hi[:, None])
    first, last = np.argmax(on, axis=1), n - 1 - np.argmax(on[:, ::-1], axis=1)
    found &= on.any(axis=1) & (first <= mid + near) & (last >= mid - near)
    # Just beyond each end: an occluder (the run was trimmed back) or off the photo.
    before, after = np.clip(first - 1, 0, n - 1), np.clip(last + 1, 0, n - 1)
    hidden_neg = (first > lo) | (first == 0) | ~ok[rows, before]
    hidden_pos = (last < hi) | (last == n - 1) | ~ok[rows, after]
    neg = np.where(found, s[first] - step / 2, np.nan)
    pos = np.where(found, s[last] + step / 2, np.nan)
    return neg, pos, found & hidden_neg, found & hidden_pos


#: The image-edge term (paper §5.4). Along each frame's line across the projected axis,
#: each end of the mask's run looks for the photo's edge within this many pixels of it,
#: outwards (a mask that stops short) or inwards (one that bleeds over the background) ...
EDGE_BAND_PX = 4.0
#: ... inwards at most this share of the run's half-width, so that a side never reaches
#: an edge in the body's middle (a label's print, a highlight) ...
EDGE_BAND_SHARE = 0.3
#: ... on the line sampled every this many pixels.
EDGE_STEP_PX = 0.25
#: An edge map's local maximum counts as an edge from this response on (the map is in
#: [0, 1]), and weighs in full from EDGE_FULL on.
EDGE_MIN = 0.15
EDGE_FULL = 0.5
#: Of several edges in the band, the one with the highest response times
#: ``1 - EDGE_NEAR (d / EDGE_BAND_PX)²`` wins (``d``: its distance from the mask's end).
EDGE_NEAR = 0.5
#: An edge on the other side of the mask's end, or at the end itself, scoring at least
#: this share of the best one's makes the evidence ambiguous, and the end stays: a drawn
#: outline's two flanks (the gradient peaks either side of the line, the mask's end
#: between them), or an outline that the mask follows and a print's stripe inside it.
EDGE_AMBIGUOUS = 0.6
#: Each end is placed where ``(x - end)² + w (x - edge)²`` is least: ``w`` is EDGE_WEIGHT
#: for a full-strength edge, down to 0 at EDGE_MIN. The mask's term is the prior that,
#: with the band, keeps the size from collapsing onto the nearest texture edge.
EDGE_WEIGHT = 9.0
#: An edge nearer the mask's end than this (px) moves nothing, and confirms the end: an
#: exact mask's end is within half a pixel of the outline, and the edge map's peak within
#: a few tenths of a pixel of it either way (blur, shading, JPEG) ...
EDGE_DEAD_PX = 1.0
#: ... and each end's move is the median over this many frames around it (a mask's error
#: runs along the body; a texture edge or a background stripe that the band reaches at
#: a few frames does not).
EDGE_ALONG_FRAMES = 21


def edge_runs(
    edges: np.ndarray, origins: np.ndarray, directions: np.ndarray, neg: np.ndarray, pos: np.ndarray, along: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The mask's runs (:func:`mask_runs`: ``neg``, ``pos`` (m,) along ``directions``
    (m, 2) from ``origins`` (m, 2)) moved towards the strongest edge of ``edges`` near
    each of their ends (the constants above say how near, how far and how sure); an end
    with no edge near stays, and so does a line with no run (NaN). ``edges``: (H, W) edge
    strengths in [0, 1], or (H, W, 2) image gradients (x, y) of which the component along
    the line counts (an outline crosses the line; the stripes of a print that run across
    a body lie along it, and count for nothing).
    ``along``: the lines are consecutive frames, and each end's move is the median of
    the moves over this many of them."""
    from scipy.ndimage import map_coordinates

    neg, pos = neg.astype(float).copy(), pos.astype(float).copy()
    ok = np.isfinite(neg) & np.isfinite(pos)
    if not ok.any():
        return neg, pos
    o, d = origins[ok], directions[ok]
    reach_in = np.minimum(EDGE_BAND_PX, EDGE_BAND_SHARE * 0.5 * (pos[ok] - neg[ok]))
    t = np.arange(-EDGE_BAND_PX, EDGE_BAND_PX + 1e-9, EDGE_STEP_PX)  # offsets outwards
    near = 1.0 - EDGE_NEAR * (t / EDGE_BAND_PX) ** 2

    def sample(s: np.ndarray) -> np.ndarray:
        """The edge response at distances ``s`` (rows, k) along each line: the map's
        strength, or a gradient's component along the line. Pixel centres at +0.5, as
        the masks are read (mask_runs floors)."""
        pts = o[:, None, :] + s[..., None] * d[:, None, :]
        at = [pts[..., 1].ravel() - 0.5, pts[..., 0].ravel() - 0.5]
        if edges.ndim == 2:
            return map_coordinates(edges, at, order=1, mode="constant", cval=0.0).reshape(s.shape)
        gx, gy = (map_coordinates(edges[..., c], at, order=1, mode="constant", cval=0.0) for c in (0, 1))
        dx, dy = (np.broadcast_to(d[:, None, c], s.shape).ravel() for c in (0, 1))
        return np.minimum(np.abs(gx * dx + gy * dy), 1.0).reshape(s.shape)

    rows = np.arange(len(o))
    for ends, sign in ((neg, -1.0), (pos, 1.0)):
        b = ends[ok]
        r = sample(b[:, None] + sign * t[None, :])
        left, mid, right = r[:, :-2], r[:, 1:-1], r[:, 2:]
        peak = np.zeros(r.shape, dtype=bool)
        peak[:, 1:-1] = (mid >= left) & (mid >= right) & (mid > np.minimum(left, right))
        peak &= (r >= EDGE_MIN) & (t[None, :] >= -reach_in[:, None])
        score = np.where(peak, r * near[None, :], -np.inf)
        j = np.argmax(score, axis=1)
        # The edges found inwards, at the mask's end (within EDGE_DEAD_PX) and outwards:
        # the best one moves the end only if it is not at the end, and if neither other
        # zone has one alike (a drawn line's two flanks; a print's stripe inside an
        # outline that the mask already follows).
        zone = np.where(t <= -EDGE_DEAD_PX, 0, np.where(t < EDGE_DEAD_PX, 1, 2))
        found = np.isfinite(score[rows, j]) & (zone[j] != 1)
        for z in range(3):
            rival = np.where(zone[None, :] == z, score, -np.inf).max(axis=1)
            found &= (zone[j] == z) | ~(rival >= EDGE_AMBIGUOUS * score[rows, j])
        # The peak to a fraction of a pixel: a parabola through the map 1 px either side
        # (the bilinear map is flat between two equal pixels, and peaks only at pixels).
        tj = t[j][:, None] + np.array([-1.0, 0.0, 1.0])[None, :]
        rl, rj, rr = sample(b[:, None] + sign * tj).T
        curv = rl - 2 * rj + rr
        safe = np.where(curv < -1e-12, curv, -1.0)
        offset = t[j] + np.where(curv < -1e-12, np.clip(0.5 * (rl - rr) / safe, -0.5, 0.5), 0.0)
        weight = EDGE_WEIGHT * np.clip((r[rows, j] - EDGE_MIN) / (EDGE_FULL - EDGE_MIN), 0.0, 1.0)
        move = np.where(found & (np.abs(offset) >= EDGE_DEAD_PX), offset * weight / (1.0 + weight), 0.0)
        if along > 1:
            move = _running_median(move, along)
        ends[ok] = b + sign * move
    return neg, pos


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    """Each value replaced by the median of the ``window`` values around it. The window
    shrinks at the ends (padding with the end's own value would hand a stray end the
    majority), and of two middle values the one nearer 0 is taken: no move, where unsure."""
    h = window // 2
    out = np.empty_like(values)
    for i in range(len(values)):
        w = np.sort(values[max(0, i - h) : i + h + 1])
        lo, hi = w[(len(w) - 1) // 2], w[len(w) // 2]
        out[i] = lo if abs(lo) <= abs(hi) else hi
    return out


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


def _frame_runs(mask, occluders, hidden_ends: bool, cap, c2, across):
    """Each frame's run across the axis (``neg``, ``pos``) and which of its ends are the
    outline seen (:func:`visible_runs` with ``occluders``, else :func:`mask_runs`),
    without those that are the end face ``cap``'s chord (:func:`_off_cap`)."""
    every = np.ones(len(c2), dtype=bool)
    seen_neg = seen_pos = every
    if occluders is None:
        neg, pos = mask_runs(mask, c2, across)
    else:
        neg, pos, hidden_neg, hidden_pos = visible_runs(mask, occluders, c2, across)
        if hidden_ends:
            seen_neg, seen_pos = ~hidden_neg, ~hidden_pos
    if cap is not None:
        neg, pos = _off_cap(cap, c2, across, neg, pos)
    return neg, pos, seen_neg, seen_pos


def _chords(cap, c2, across, mask, occluders) -> np.ndarray:
    """Which frames' runs across the axis are the end face ``cap``'s chord
    (:func:`_off_cap`), the other parts' pixels ``occluders`` counted as the body's."""
    neg, pos = mask_runs(mask if occluders is None else mask | occluders, c2, across)
    off, _ = _off_cap(cap, c2, across, neg, pos)
    return np.isfinite(neg) & ~np.isfinite(off)


def _behind_cap(sizes, cap, mask, occluders, k, pts, tang, ref, half, c2, across, d2n) -> np.ndarray:
    """``sizes`` with the frames behind the end face ``cap`` sized, for a sweep in which no
    other frame was measured: a cup seen from above whose rim hides all but a crescent
    of its side. Filled in, they would all keep the profile's size, so a cup narrowing
    downwards came out a short cylinder; each takes the largest section that stays
    inside the mask instead, which is the crescent's outline below the rim
    (:func:`_inscribed`). Taken also where other frames are measured, it moved sizes that
    were right: a benchmark teapot went from 1.55% to 2.58% (docs/modeling.md)."""
    behind = (d2n >= 1e-9) & _chords(cap, c2, across, mask, occluders)
    behind[0] = False
    out = sizes.copy()
    if behind.any():
        seen = mask if occluders is None else mask | occluders
        guess = np.full(int(behind.sum()), float(sizes[0]))
        out[behind] = _inscribed(seen, k, pts[behind], tang[behind], ref, half, guess)
    return out


def _filled(sizes: np.ndarray, size0: float) -> np.ndarray:
    """Frames not measured take their size between the nearest measured ones (all of
    them ``size0`` with fewer than two)."""
    valid = np.isfinite(sizes)
    if valid.sum() < 2:
        return np.full_like(sizes, size0)
    idx = np.arange(len(sizes))
    return np.interp(idx, idx[valid], sizes[valid])


def _off_cap(cap: np.ndarray, c2, across, neg, pos) -> tuple[np.ndarray, np.ndarray]:
    """The runs with those of frames past the first whose two ends both lie on the end
    face ``cap`` (a pixel inside each end) set to NaN. Seen from above, the sections just
    below the rim hide behind the top face: the run there is the face's chord, as wide
    as the rim, whatever the section's size (a cup narrowing downwards came out wider
    there). Such frames take their size between the profile's and the first measured
    frame's."""
    h, w = cap.shape

    def on_cap(ends: np.ndarray) -> np.ndarray:
        p = c2 + np.nan_to_num(ends)[:, None] * across
        xi = np.clip(np.floor(p[:, 0]).astype(int), 0, w - 1)
        yi = np.clip(np.floor(p[:, 1]).astype(int), 0, h - 1)
        return cap[yi, xi]

    chord = np.isfinite(neg) & on_cap(neg + 1.0) & on_cap(pos - 1.0)
    chord[0] = False
    return np.where(chord, np.nan, neg), np.where(chord, np.nan, pos)


def _sized(k, pts, tang, ref, half, c2, across, neg, pos, seen_neg, seen_pos) -> np.ndarray:
    """Each frame's section size whose projection spans its run's seen ends (both: the
    run's width against the section's extent across the axis); NaN where none is seen."""
    width = np.where(seen_neg, -neg, 0.0) + np.where(seen_pos, pos, 0.0)
    unit = section_outlines(pts, tang, ref, half)
    lo, hi = _span(k, unit, c2, across)
    extent = np.where(seen_neg, -lo, 0.0) + np.where(seen_pos, hi, 0.0)
    good = np.isfinite(width) & (extent > 1e-9) & (seen_neg | seen_pos)
    # Projected extent is nearly linear in the section size: two fixed-point steps.
    size = np.where(good, width / np.where(good, extent, 1.0), np.nan)
    scaled = pts[:, None, :] + np.nan_to_num(size)[:, None, None] * (unit - pts[:, None, :])
    lo, hi = _span(k, scaled, c2, across)
    extent = np.where(seen_neg, -lo, 0.0) + np.where(seen_pos, hi, 0.0)
    return np.where(good, size * width / np.maximum(extent, 1e-9), np.nan)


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
    edges: np.ndarray | None = None,
    occluders: np.ndarray | None = None,
    hidden_ends: bool = False,
    cap: np.ndarray | None = None,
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
    ``edges``: the photo's edge map at the mask's resolution; each frame's run across the
    axis is then moved towards the edges near its ends (:func:`edge_runs`) before the
    size is fitted to it (the first frame stays the profile's); None: the mask alone.
    ``occluders``: other parts' pixels, which the runs across the axis go on across
    (:func:`visible_runs`); None: the mask's own runs. ``hidden_ends``: and a frame whose
    run has one end hidden by them, or by the photo's border, is sized from its other
    side alone (about the projected centre, through the section's own projection); one
    with both ends hidden is not measured. ``cap``: the mask of the end face the sweep
    starts from (its profile); a frame whose run ends both lie on it is not measured
    (:func:`_off_cap`), and where no frame is, those are sized by :func:`_behind_cap`.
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
    neg, pos, seen_neg, seen_pos = _frame_runs(mask, occluders, hidden_ends, cap, c2, across)
    if edges is not None:
        neg, pos = edge_runs(edges, c2, across, neg, pos, along=EDGE_ALONG_FRAMES)
    size = _sized(k, pts, tang, ref, half, c2, across, neg, pos, seen_neg, seen_pos)
    good = (d2n >= 1e-9) & np.isfinite(size)
    good[0] = False
    sizes[good] = size[good]
    behind = cap is not None and good.sum() < 2
    if behind:
        sizes = _behind_cap(sizes, cap, mask, occluders, k, pts, tang, ref, half, c2, across, d2n)
    sizes = _filled(sizes, size0)
    if hold_end:
        held = _hold_end(pts, tang, c2, sizes, k, ref, half)
        if inscribed_end:
            zone = held != sizes
            if zone.any():
                guess = np.where(zone, held, np.nan)[1:]
                # A section behind another part is not outside the mask there.
                seen = mask if occluders is None else mask | occluders
                ins = _inscribed(seen, k, pts[1:], tang[1:], ref, half, 0.5 * guess * 1.0001)
                ins = np.concatenate([[np.nan], ins])
                held = np.where(zone & np.isfinite(ins), np.minimum(held, ins), held)
        sizes = held
    sizes = laplacian_smooth(sizes)
    sizes[0] = size0
    return SweptAxis(pts, tang, np.maximum(sizes, 1e-3 * size0), behind_cap=behind)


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
