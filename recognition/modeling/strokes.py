"""3-Sweep strokes -> a part's profile and body masks, snapped to the photo's edges.

In the 3-Sweep method (Chen et al. 2013) the user gives a part with three strokes: two
across its visible end for the profile, a third along the body for its axis. Here, in
photo pixels (x right, y down):

- a cylinder (:class:`CylinderStrokes`): ``across``, the two ends of the visible end's
  ellipse as seen (its major axis); ``width``, one point on the ellipse's rim off that
  diameter (it gives the minor semi-axis); ``axis``, a polyline from the end's centre
  along the body to the far end's centre;
- a box (:class:`BoxStrokes`): ``corners``, three consecutive corners of the visible end
  face (the fourth completes the parallelogram); ``axis`` as above.

:func:`masks_from_strokes` snaps them to the photo and draws the masks the modeling stage
takes (a profile mask, and a body mask that holds it):

1. Edges: Canny on the blurred gray photo, each edge pixel with its gradient's
   orientation (:class:`EdgeMap`).
2. The end. A cylinder's: each point of the stroked ellipse searches along its normal,
   within :data:`SNAP_PX`, for the nearest edge whose gradient runs along that normal
   (so the radial stripes of a lid's print do not count), and the ellipse is fitted
   again to what was found (``cv2.fitEllipseDirect``) when enough was found and the fit
   stays near the strokes. A box's: the two stroked sides are moved the same way onto
   the edges (a robust line each), and the fourth corner, which the parallelogram only
   guesses under perspective, is searched where the two sides to it run along edges.
3. The body: the end's outline copied to the axis's far end, there scaled by ``scale``
   and stretched along the axis by ``stretch`` (perspective: a far end is smaller and,
   further below the camera, seen rounder), and the convex hull of the two (of each
   consecutive pair along a bent axis). Its far end (within :data:`END_SEARCH` of the
   stroke's, and a few px across it), its scale (within :data:`SCALE_BAND`, so that the
   print's edges far inside the body cannot collapse it) and its stretch are fitted to
   the edges: each px of the outline away from the end scores by its distance to the
   nearest edge of its own orientation, truncated at :data:`TRUNCATE_PX`, less what it
   would score there by chance, and the scores are summed (:func:`_cost`). A truncated
   score is robust: a px with no edge near costs the same wherever it is.

A stroke that cannot define a profile raises :class:`~autosweep_cad.errors.BadInputError`
in one sentence naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import numpy.typing as npt

from autosweep_cad.errors import BadInputError
from recognition.modeling.axis import arc_length

__all__ = [
    "BoxStrokes",
    "CylinderStrokes",
    "EdgeMap",
    "StrokeMasks",
    "masks_from_strokes",
]

#: A stroke (and a box's side) is at least this long, px.
MIN_STROKE_PX = 8.0
#: The width point lies at least this far off the across stroke's line, px.
MIN_WIDTH_PX = 2.0
#: The gray photo is blurred by this sigma (px) before Canny, whose thresholds follow.
BLUR_SIGMA = 1.5
CANNY = (8, 24)
#: Edge orientations are put in this many bins over 180 degrees; a point matches the
#: edges of its own bin and the two beside it (+-1.5 bins: +-34 degrees).
ORIENT_BINS = 8
#: The end's outline searches this far along its normals for an edge, px ...
SNAP_PX = 6
#: ... and is fitted again when at least this share of its points found one, and the fit
#: moves its centre at most ``SNAP_PX`` + 20 % of its semi-major and its axes by at most 25 %.
SNAP_FOUND_SHARE = 0.4
SNAP_MAX_AXIS_CHANGE = 0.25
#: A face's fourth corner is searched this share of its longest stroked side around the
#: parallelogram's guess.
FOURTH_SEARCH = 0.4
#: ... each of its sides turned at most this much from the side opposite, degrees.
FOURTH_TURN_DEG = 45.0
#: The support an outline px has by chance is the mean over a square this many px a side.
CHANCE_PX = 41
#: The body's outline: its distance to an edge counts up to this many px.
TRUNCATE_PX = 4.0
#: Its far end is searched within this share of the axis stroke's length (at least
#: END_SEARCH_MIN_PX) of the stroke's end ...
END_SEARCH = 0.15
END_SEARCH_MIN_PX = 10.0
#: ... its far end's size within this band of the end's (perspective makes it smaller
#: or larger; the band keeps the print's edges inside the body from collapsing it) ...
SCALE_BAND = (0.7, 1.35)
#: ... its extent along the axis within this band of the end's (:func:`_sections`) ...
STRETCH_BAND = (0.6, 4.0)
#: ... (the scale changing the far end's outline by at most this share of the axis's
#: length, as perspective does: a slab seen from above keeps its face's size) ...
PERSPECTIVE_SHARE = 0.5
#: ... the stretch by at most this share (the generated cans' far ends are seen at most
#: 0.14 of the axis's length longer along it than their tops) ...
STRETCH_SHARE = 0.25
#: ... and a straight axis's far end within this many px across the stroke.
ACROSS_SEARCH_PX = 5.0
#: Cost, per px that the far end moves from the stroke's beyond END_FREE_PX, in px of
#: outline support (see :func:`_cost`): a hand's stroke ends within a few px, and the far
#: end's place and its stretch trade off against each other on the photo.
END_PRIOR = 0.5
END_FREE_PX = 4.0
#: ... and per unit of the far section's scale away from 1 (where no edges tell, the body
#: keeps the end's size).
SCALE_PRIOR = 1.0
#: ... and per unit of its stretch away from 1 (a far end with no edges of its own, a
#: dark part on a dark floor, is not stretched onto its shadow's edges).
STRETCH_PRIOR = 2.0
#: An axis polyline is straight when no point is further than this share of its chord
#: (at least 3 px) from the chord.
STRAIGHT_SHARE = 0.05

Points = npt.ArrayLike


@dataclass(frozen=True)
class CylinderStrokes:
    """``across`` : (2, 2), ``width`` : (2,), ``axis`` : (n, 2), photo pixels."""

    across: Points
    width: Points
    axis: Points


@dataclass(frozen=True)
class BoxStrokes:
    """``corners`` : (3, 2) consecutive corners of the visible end face, ``axis`` : (n, 2)."""

    corners: Points
    axis: Points


@dataclass(frozen=True)
class StrokeMasks:
    """The masks (H, W) bool (the body holds the profile), whether it is a cylinder, the
    snapped end's outline (m, 2) and the body's axis (n, 2) as fitted to the edges (from
    the snapped end's centre to the far end's), px."""

    profile: np.ndarray
    body: np.ndarray
    cylinder: bool
    end: np.ndarray
    axis: np.ndarray

    @property
    def far_end(self) -> tuple[float, float]:
        """The pixel (x, y) where the body's axis ends, snapped to the photo's edges: what
        the modeling stage takes as the body's far end (``fit_parts(ends=...)``), which a
        straight body's length follows from."""
        return float(self.axis[-1, 0]), float(self.axis[-1, 1])


# ---------------------------------------------------------------------- checking strokes
def _px(length: float) -> str:
    """A length in px to one decimal, rounded down (7.97 px is "7.9 px", under 8)."""
    return f"{math.floor(length * 10) / 10:.1f} px"


def _points(value: Points, name: str, shape: tuple[int | None, int], w: int, h: int) -> np.ndarray:
    """``value`` as float (n, 2) in the photo, or BadInputError naming the stroke."""
    try:
        pts = np.asarray(value, dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        raise BadInputError(f"{name} stroke", "must be x, y pixel pairs") from None
    n = shape[0]
    if (n is not None and len(pts) != n) or (n is None and len(pts) < 2) or len(pts) > 1000:
        want = f"{n} point{'s' if n != 1 else ''}" if n is not None else "2 to 1000 points"
        raise BadInputError(f"{name} stroke", f"needs {want} (got {len(pts)})")
    if not np.isfinite(pts).all():
        raise BadInputError(f"{name} stroke", "its points must be finite numbers")
    off = (pts[:, 0] < 0) | (pts[:, 0] > w - 1) | (pts[:, 1] < 0) | (pts[:, 1] > h - 1)
    if off.any():
        x, y = pts[np.argmax(off)]
        raise BadInputError(f"{name} stroke", f"point ({x:.0f}, {y:.0f}) is off the {w}x{h} photo")
    return pts


def _segments_cross(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> bool:
    def orient(a, b, c) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2, d3, d4 = orient(r, s, p), orient(r, s, q), orient(p, q, r), orient(p, q, s)
    return d1 * d2 < 0 and d3 * d4 < 0


def _checked_axis(value: Points, w: int, h: int) -> np.ndarray:
    """The axis polyline (n, 2), repeated points dropped; BadInputError when it is under
    :data:`MIN_STROKE_PX` long or crosses itself."""
    pts = _points(value, "axis", (None, 2), w, h)
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6]
    pts = pts[keep]
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
    if length < MIN_STROKE_PX:
        raise BadInputError("axis stroke", f"is {_px(length)} long; it must be at least {MIN_STROKE_PX:g} px")
    for i in range(len(pts) - 1):
        for j in range(i + 2, len(pts) - 1):
            if _segments_cross(pts[i], pts[i + 1], pts[j], pts[j + 1]):
                raise BadInputError("axis stroke", f"crosses itself (segments {i} and {j})")
    return pts


@dataclass(frozen=True)
class _Ellipse:
    """centre (2,), semi-axes a >= b, angle of the major axis (radians)."""

    centre: np.ndarray
    a: float
    b: float
    angle: float

    def points(self, n: int = 96) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) points on the rim and their outward unit normals."""
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        c, s = math.cos(self.angle), math.sin(self.angle)
        rot = np.array([[c, -s], [s, c]])
        local = np.column_stack([self.a * np.cos(t), self.b * np.sin(t)])
        normal = np.column_stack([self.b * np.cos(t), self.a * np.sin(t)])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        return self.centre + local @ rot.T, normal @ rot.T


def _stroked_ellipse(strokes: CylinderStrokes, w: int, h: int) -> _Ellipse:
    across = _points(strokes.across, "across", (2, 2), w, h)
    width = _points(strokes.width, "width", (1, 2), w, h)[0]
    diameter = float(np.linalg.norm(across[1] - across[0]))
    if diameter < MIN_STROKE_PX:
        raise BadInputError("across stroke", f"is {_px(diameter)} long; it must be at least {MIN_STROKE_PX:g} px")
    centre = across.mean(axis=0)
    u = (across[1] - across[0]) / diameter
    x, y = (width - centre) @ u, (width - centre) @ np.array([-u[1], u[0]])
    a = diameter / 2
    if abs(y) < MIN_WIDTH_PX:
        raise BadInputError("width stroke", "lies on the across stroke's line: put it on the rim, off that diameter")
    if abs(x) >= a * 0.98:
        raise BadInputError("width stroke", "lies beyond the across stroke's ends: put it on the end's rim")
    b = abs(y) / math.sqrt(1 - (x / a) ** 2)
    if b > a * 1.02:
        raise BadInputError(
            "width stroke", "gives an ellipse wider than the across stroke is long: across is the longest diameter"
        )
    return _Ellipse(centre, a, min(b, a), math.atan2(u[1], u[0]))


def _stroked_quad(strokes: BoxStrokes, w: int, h: int) -> np.ndarray:
    """(4, 2) the end face's corners in order, the fourth completing the parallelogram."""
    c = _points(strokes.corners, "corners", (3, 2), w, h)
    for i, j in ((0, 1), (1, 2)):
        side = float(np.linalg.norm(c[j] - c[i]))
        if side < MIN_STROKE_PX:
            raise BadInputError(
                "corners stroke",
                f"corners {i} and {j} are {_px(side)} apart; a side must be at least {MIN_STROKE_PX:g} px",
            )
    e1, e2 = c[0] - c[1], c[2] - c[1]
    cross = abs(e1[0] * e2[1] - e1[1] * e2[0])
    if cross < MIN_WIDTH_PX * max(np.linalg.norm(e1), np.linalg.norm(e2)):
        raise BadInputError("corners stroke", "its three corners lie on one line: they must span the end face")
    quad = np.array([c[0], c[1], c[2], c[0] + c[2] - c[1]])
    fourth = quad[3]
    if not (0 <= fourth[0] <= w - 1 and 0 <= fourth[1] <= h - 1):
        raise BadInputError(
            "corners stroke", f"the face's fourth corner ({fourth[0]:.0f}, {fourth[1]:.0f}) is off the photo"
        )
    return quad


# ---------------------------------------------------------------------- edges
@dataclass(frozen=True)
class EdgeMap:
    """Canny edges of a photo by orientation: ``near[k]`` (H, W) float32 is the distance to
    the nearest edge pixel whose gradient orientation is within 1.5 bins of bin ``k``
    (bins of 180 / :data:`ORIENT_BINS` degrees, orientation modulo 180 degrees);
    ``on[k]`` the edge pixels themselves."""

    near: np.ndarray
    on: np.ndarray
    chance: np.ndarray

    @classmethod
    def of(cls, image: np.ndarray) -> EdgeMap:
        import cv2

        gray = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
        blur = cv2.GaussianBlur(gray, (0, 0), BLUR_SIGMA)
        edges = cv2.Canny(blur, CANNY[0], CANNY[1], L2gradient=True) > 0
        gx = cv2.Sobel(blur, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(blur, cv2.CV_32F, 0, 1, ksize=3)
        theta = np.mod(np.arctan2(gy, gx), np.pi)
        bins = np.minimum((theta / (np.pi / ORIENT_BINS)).astype(int), ORIENT_BINS - 1)
        near, on, chance = [], [], []
        for k in range(ORIENT_BINS):
            mine = edges & np.isin(bins, [(k - 1) % ORIENT_BINS, k, (k + 1) % ORIENT_BINS])
            on.append(mine)
            near.append(cv2.distanceTransform(np.where(mine, 0, 255).astype(np.uint8), cv2.DIST_L2, 3))
            support = 1.0 - np.minimum(near[-1], TRUNCATE_PX) / TRUNCATE_PX
            chance.append(cv2.blur(support, (CHANCE_PX, CHANCE_PX), borderType=cv2.BORDER_REFLECT))
        return cls(np.stack(near), np.stack(on), np.stack(chance))

    def bin_of(self, normals: np.ndarray) -> np.ndarray:
        """(n,) the orientation bin of each (n, 2) normal."""
        theta = np.mod(np.arctan2(normals[:, 1], normals[:, 0]), np.pi)
        return np.minimum((theta / (np.pi / ORIENT_BINS)).astype(int), ORIENT_BINS - 1)

    def distance(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(n,) each point's distance to the nearest edge of its normal's orientation
        (:data:`TRUNCATE_PX` off the photo)."""
        _, h, w = self.near.shape
        xi, yi = np.floor(points[:, 0]).astype(int), np.floor(points[:, 1]).astype(int)
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        out = np.full(len(points), TRUNCATE_PX)
        out[ok] = self.near[self.bin_of(normals[ok]), yi[ok], xi[ok]]
        return np.minimum(out, TRUNCATE_PX)

    def chance_at(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(n,) the support a point of that orientation has by chance there (the mean
        support over :data:`CHANCE_PX` around it: high on a tiled floor, 0 on a bare one)."""
        _, h, w = self.chance.shape
        xi = np.clip(np.floor(points[:, 0]).astype(int), 0, w - 1)
        yi = np.clip(np.floor(points[:, 1]).astype(int), 0, h - 1)
        return self.chance[self.bin_of(normals), yi, xi]

    def snap(self, points: np.ndarray, normals: np.ndarray, reach: int) -> np.ndarray:
        """(n, 2) each point moved along its normal to the nearest edge of its orientation
        within ``reach`` px; NaN where there is none."""
        _, h, w = self.on.shape
        offsets = np.array(sorted(range(-reach, reach + 1), key=abs), dtype=float)
        cand = points[:, None, :] + offsets[None, :, None] * normals[:, None, :]
        xi, yi = np.floor(cand[..., 0]).astype(int), np.floor(cand[..., 1]).astype(int)
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        bins = np.broadcast_to(self.bin_of(normals)[:, None], xi.shape)
        hit = np.zeros(xi.shape, dtype=bool)
        hit[ok] = self.on[bins[ok], yi[ok], xi[ok]]
        first = np.argmax(hit, axis=1)
        found = hit[np.arange(len(points)), first]
        out = np.full(points.shape, np.nan)
        out[found] = cand[np.arange(len(points)), first][found]
        return out


# ---------------------------------------------------------------------- snapping the end
def _snapped_ellipse(stroked: _Ellipse, edges: EdgeMap) -> _Ellipse:
    """The stroked ellipse fitted again to the edges along its normals (twice, the second
    time within half the reach), or as stroked when too little was found or the fit
    strays from the strokes."""
    import cv2

    now = stroked
    for reach in (SNAP_PX, SNAP_PX // 2):
        pts, normals = now.points()
        found = edges.snap(pts, normals, reach)
        good = found[np.isfinite(found[:, 0])]
        if len(good) < max(6, SNAP_FOUND_SHARE * len(pts)):
            break
        (cx, cy), (d1, d2), ang = cv2.fitEllipseDirect(good.astype(np.float32))
        angle = math.radians(ang)
        if d2 > d1:
            d1, d2, angle = d2, d1, angle + math.pi / 2
        fit = _Ellipse(np.array([cx, cy]), d1 / 2, d2 / 2, angle)
        moved = float(np.linalg.norm(fit.centre - stroked.centre))
        if not (
            math.isfinite(fit.a)
            and moved <= SNAP_PX + 0.2 * stroked.a
            and abs(fit.a / stroked.a - 1) <= SNAP_MAX_AXIS_CHANGE
            and abs(fit.b / stroked.b - 1) <= max(SNAP_MAX_AXIS_CHANGE, (SNAP_PX + 1) / stroked.b)
        ):
            break
        now = fit
    return now


def _side_line(p: np.ndarray, q: np.ndarray, centre: np.ndarray, edges: EdgeMap) -> tuple[np.ndarray, np.ndarray]:
    """The line (a point, a unit direction) of the stroked side ``p``-``q`` moved onto the
    edges along its normal (a robust line through what was found, away from the
    corners), or the side's own when too little was found."""
    import cv2

    d = (q - p) / np.linalg.norm(q - p)
    n = np.array([-d[1], d[0]])
    pts = p + np.outer(np.linspace(0.15, 0.85, 24), q - p)
    found = edges.snap(pts, np.tile(n, (len(pts), 1)), SNAP_PX)
    good = found[np.isfinite(found[:, 0])]
    if len(good) < SNAP_FOUND_SHARE * len(pts):
        return p, d
    vx, vy, x0, y0 = cv2.fitLine(good.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    return np.array([x0, y0]), np.array([vx, vy])


def _segments_support(starts: np.ndarray, ends: np.ndarray, edges: EdgeMap, n: int = 32) -> np.ndarray:
    """(k,) the mean support (as in :func:`_cost`) of each segment ``starts[i]``-``ends[i]``
    ((k, 2) each), away from its ends."""
    ts = np.linspace(0.05, 0.95, n)
    pts = starts[:, None, :] + ts[None, :, None] * (ends - starts)[:, None, :]
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    normals = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(length[:, None], 1e-9)
    near = edges.distance(pts.reshape(-1, 2), np.repeat(normals, n, axis=0)).reshape(len(starts), n)
    return (1.0 - near / TRUNCATE_PX).mean(axis=1)


def _fourth_corner(quad: np.ndarray, edges: EdgeMap) -> np.ndarray:
    """The fourth corner, which the parallelogram only guesses under perspective: the
    point within :data:`FOURTH_SEARCH` of the face's size around the guess whose two sides
    to corners 2 and 0 run along the edges best, each side turned at most
    :data:`FOURTH_TURN_DEG` from its opposite side and at least half as long."""
    guess = quad[3]
    reach = FOURTH_SEARCH * float(max(np.linalg.norm(quad[2] - quad[1]), np.linalg.norm(quad[0] - quad[1])))
    best = guess
    for step, span in ((2.0, reach), (0.5, 3.0)):
        offs = np.arange(-span, span + 1e-9, step)
        grid = best + np.stack(np.meshgrid(offs, offs), axis=-1).reshape(-1, 2)
        grid = grid[
            _like_opposite(grid - quad[2], quad[0] - quad[1]) & _like_opposite(grid - quad[0], quad[2] - quad[1])
        ]
        if not len(grid):
            break
        support = _segments_support(np.repeat(quad[2][None], len(grid), 0), grid, edges)
        support += _segments_support(grid, np.repeat(quad[0][None], len(grid), 0), edges)
        support -= 1e-3 * np.linalg.norm(grid - guess, axis=1)
        best = grid[int(np.argmax(support))]
    return best


def _like_opposite(sides: np.ndarray, opposite: np.ndarray) -> np.ndarray:
    """(k,) whether each side (k, 2) turns at most :data:`FOURTH_TURN_DEG` from the
    ``opposite`` side (2,) and is at least half its length."""
    length = np.linalg.norm(sides, axis=1)
    want = float(np.linalg.norm(opposite))
    cos = (sides @ opposite) / np.maximum(length * want, 1e-9)
    return (cos >= math.cos(math.radians(FOURTH_TURN_DEG))) & (length >= 0.5 * want)


def _meet(p0: np.ndarray, d0: np.ndarray, p1: np.ndarray, d1: np.ndarray) -> np.ndarray | None:
    m = np.column_stack([d0, -d1])
    if abs(np.linalg.det(m)) < 1e-6:
        return None
    s, _ = np.linalg.solve(m, p1 - p0)
    return p0 + s * d0


def _snapped_quad(quad: np.ndarray, edges: EdgeMap) -> np.ndarray:
    """The stroked face snapped to the edges: the two sides through the middle corner
    moved onto the edges along their normals (:func:`_side_line`), the corners where
    they meet; the fourth corner, which the strokes only guess, searched
    (:func:`_fourth_corner`). A corner that would move too far keeps the strokes'."""
    centre = quad.mean(axis=0)
    lines = [_side_line(quad[0], quad[1], centre, edges), _side_line(quad[1], quad[2], centre, edges)]
    out = quad.copy()
    corner = _meet(*lines[0], *lines[1])
    if corner is not None and np.linalg.norm(corner - quad[1]) <= 2 * SNAP_PX:
        out[1] = corner
    for i, line in ((0, lines[0]), (2, lines[1])):
        nearest = line[0] + ((quad[i] - line[0]) @ line[1]) * line[1]  # the stroked corner, onto its snapped side
        if np.linalg.norm(nearest - quad[i]) <= SNAP_PX:
            out[i] = nearest
    out[3] = _fourth_corner(out, edges)
    return out


def _quad_centre(quad: np.ndarray) -> np.ndarray:
    """Where the face's diagonals cross: the image of its centre under perspective."""
    d0, d1 = quad[2] - quad[0], quad[3] - quad[1]
    m = np.column_stack([d0, -d1])
    if abs(np.linalg.det(m)) < 1e-9:
        return quad.mean(axis=0)
    s, _ = np.linalg.solve(m, quad[1] - quad[0])
    return quad[0] + s * d0


# ---------------------------------------------------------------------- the body
def _sections(
    end: np.ndarray, centre: np.ndarray, path: np.ndarray, scale: float, stretch: float = 1.0
) -> list[np.ndarray]:
    """The end's outline (m, 2) copied to each point of ``path`` (n, 2; path[0] is the
    end's centre), its size going linearly from 1 to ``scale`` along the path's length and
    its extent along the axis's chord from 1 to ``stretch`` times that (perspective: a
    far end further below the camera is seen rounder)."""
    seg = arc_length(path)
    share = seg / max(seg[-1], 1e-9)
    u = (path[-1] - path[0]) / max(float(np.linalg.norm(path[-1] - path[0])), 1e-9)
    off = end - centre
    along = np.outer(off @ u, u)
    return [p + (1 + (scale - 1) * f) * (off + (stretch - 1) * f * along) for p, f in zip(path, share, strict=True)]


def _outline(
    end: np.ndarray, centre: np.ndarray, path: np.ndarray, scale: float, stretch: float
) -> tuple[np.ndarray, np.ndarray]:
    """The swept body's outline away from the end (the hull of consecutive sections,
    less the hull's sides that lie on the end itself), sampled every px: points (k, 2)
    and their normals."""
    import cv2

    secs = _sections(end, centre, path, scale, stretch)
    pts, normals = [], []
    m = len(end)
    for i in range(len(secs) - 1):
        both = np.vstack([secs[i], secs[i + 1]]).astype(np.float32)
        hull = cv2.convexHull(both, returnPoints=False).ravel()
        for a, b in zip(hull, np.roll(hull, -1), strict=True):
            if i == 0 and a < m and b < m:
                continue  # a side of the end itself: snapped already
            p, q = both[int(a)].astype(float), both[int(b)].astype(float)
            length = float(np.linalg.norm(q - p))
            if length < 1e-9:
                continue
            k = max(1, int(length))
            ts = (np.arange(k) + 0.5) / k
            pts.append(p + np.outer(ts, q - p))
            d = (q - p) / length
            normals.append(np.tile([-d[1], d[0]], (k, 1)))
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(pts), np.vstack(normals)


def _cost(edges: EdgeMap, end, centre, path, scale, stroke_end, stretch: float = 1.0) -> float:
    """Minus the body outline's support: each px of it scores ``1 - d / TRUNCATE_PX`` for
    its distance ``d`` to an edge of its orientation (truncated: 0 from there on), less
    what a px there scores by chance (:meth:`EdgeMap.chance_at`: a tiled floor supports
    any outline, so a longer one gains nothing there). A summed score, not a mean: a
    ring of the print inside the body (a label's lower edge) matches an end arc as well
    as the true end does, but only the true end has the sides all the way down; and where the photo shows no edge (a dark part on a dark floor)
    no length scores better than another, and the strokes stand."""
    pts, normals = _outline(end, centre, path, scale, stretch)
    if not len(pts):
        return math.inf
    support = float((1.0 - edges.distance(pts, normals) / TRUNCATE_PX - edges.chance_at(pts, normals)).sum())
    moved = max(0.0, float(np.linalg.norm(path[-1] - stroke_end)) - END_FREE_PX)
    prior = END_PRIOR * moved + SCALE_PRIOR * abs(scale - 1) + STRETCH_PRIOR * abs(stretch - 1)
    prior += 1e-3 * float(np.linalg.norm(path[-1] - stroke_end))
    return prior - support


def _is_straight(axis: np.ndarray) -> bool:
    chord = axis[-1] - axis[0]
    length = float(np.linalg.norm(chord))
    d = chord / length
    off = np.abs((axis - axis[0]) @ np.array([-d[1], d[0]]))
    return bool(off.max() <= max(3.0, STRAIGHT_SHARE * length))


def _path(centre: np.ndarray, axis: np.ndarray, straight: bool) -> np.ndarray:
    """The axis as swept: from the snapped end's centre; straight, to the stroke's end;
    else the stroke shifted to start there, resampled every 4 px."""
    if straight:
        return np.array([centre, axis[-1]])
    path = axis - axis[0] + centre
    seg = arc_length(path)
    at = np.linspace(0, seg[-1], max(3, int(seg[-1] / 4)))
    return np.column_stack([np.interp(at, seg, path[:, 0]), np.interp(at, seg, path[:, 1])])


def _moved_end(path: np.ndarray, along: float, across: float) -> np.ndarray:
    """``path`` with its far end moved ``along`` px along its last direction (a straight
    one also ``across`` px across it), the rest stretched in proportion."""
    d = path[-1] - path[-2]
    d /= np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    if len(path) == 2:
        return np.array([path[0], path[1] + along * d + across * n])
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    grow = (length + along) / length
    return path[0] + (path - path[0]) * grow if grow > 0 else path[:2]


def _fit_body(edges: EdgeMap, end: np.ndarray, centre: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The path's far end, and the far section's scale and stretch (:func:`_sections`),
    that fit the edges best: a coarse joint search of the far end's scale and stretch, then
    two rounds over each of the four in turn."""
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    reach = max(END_SEARCH_MIN_PX, END_SEARCH * length)
    alongs = np.arange(-reach, reach + 0.5, 1.0)
    acrosses = np.linspace(-ACROSS_SEARCH_PX, ACROSS_SEARCH_PX, 11) if len(path) == 2 else np.zeros(1)
    u = (path[-1] - path[0]) / max(float(np.linalg.norm(path[-1] - path[0])), 1e-9)
    size, extent = float(np.linalg.norm(end - centre, axis=1).max()), float(np.abs((end - centre) @ u).max())
    scales = np.arange(SCALE_BAND[0], SCALE_BAND[1] + 1e-9, 0.025)
    scales = scales[np.abs(scales - 1) * size <= PERSPECTIVE_SHARE * length + 1.0]
    stretches = np.arange(STRETCH_BAND[0], STRETCH_BAND[1] + 1e-9, 0.05)
    stretches = stretches[np.abs(stretches - 1) * extent <= STRETCH_SHARE * length + 1.0]
    stroke_end = path[-1]
    x = {"along": 0.0, "across": 0.0, "scale": 1.0, "stretch": 1.0}

    def cost(**change: float) -> float:
        y = {**x, **change}
        moved = _moved_end(path, y["along"], y["across"])
        return _cost(edges, end, centre, moved, y["scale"], stroke_end, y["stretch"])

    # First the far end's shape jointly, on a coarse grid (one at a time, a wide far end
    # can stick where a round one fits better), then each in turn.
    x["scale"], x["stretch"] = min(
        ((float(a), float(b)) for a in scales[::2] for b in stretches[::2]),
        key=lambda ab: cost(scale=ab[0], stretch=ab[1]),
    )
    for _ in range(2):
        x["scale"] = float(min(scales, key=lambda v: cost(scale=v)))
        x["across"] = float(min(acrosses, key=lambda v: cost(across=v)))
        x["stretch"] = float(min(stretches, key=lambda v: cost(stretch=v)))
        x["along"] = float(min(alongs, key=lambda v: cost(along=v)))
    return _moved_end(path, x["along"], x["across"]), x["scale"], x["stretch"]


def _filled(polygons: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the pixels whose centres lie in the convex hull of any of ``polygons``
    ((m, 2) each, in the masks' convention: pixel (i, j) covers [i, i + 1) x [j, j + 1)),
    drawn to 1/16 px."""
    import cv2

    canvas = np.zeros(shape, dtype=np.uint8)
    for poly in polygons:
        hull = cv2.convexHull(np.rint((poly - 0.5) * 16).astype(np.int32))
        cv2.fillConvexPoly(canvas, hull, 1, lineType=cv2.LINE_8, shift=4)
    return canvas > 0


def masks_from_strokes(image: np.ndarray, strokes: CylinderStrokes | BoxStrokes) -> StrokeMasks:
    """A part's profile and body masks from its 3-Sweep strokes on ``image`` (H, W, 3)
    uint8, snapped to the photo's edges (see the module docstring)."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise BadInputError("photo", f"must be an (H, W, 3) uint8 array (got {image.shape} {image.dtype})")
    h, w = image.shape[:2]
    cylinder = isinstance(strokes, CylinderStrokes)
    if isinstance(strokes, CylinderStrokes):
        ellipse: _Ellipse | None = _stroked_ellipse(strokes, w, h)
    elif isinstance(strokes, BoxStrokes):
        ellipse, quad = None, _stroked_quad(strokes, w, h)
    else:
        raise BadInputError("strokes", "must be a cylinder's (across, width, axis) or a box's (corners, axis)")
    axis = _checked_axis(strokes.axis, w, h)
    edges = EdgeMap.of(image)
    if ellipse is not None:
        snapped = _snapped_ellipse(ellipse, edges)
        end, centre = snapped.points(72)[0], snapped.centre
    else:
        end = _snapped_quad(quad, edges)
        centre = _quad_centre(end)
    if float(np.linalg.norm(axis[-1] - centre)) < MIN_STROKE_PX:
        raise BadInputError("axis stroke", "ends at the end's centre: draw it along the body to its far end")
    path, scale, stretch = _fit_body(edges, end, centre, _path(centre, axis, _is_straight(axis)))
    profile = _filled([end], (h, w))
    secs = _sections(end, centre, path, scale, stretch)
    body = _filled([np.vstack([a, b]) for a, b in pairwise(secs)], (h, w)) | profile
    return StrokeMasks(profile, body, cylinder, end, path)
