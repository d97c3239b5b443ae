"""The paper's cuboid profile fit (§5.2): a box's end face, length and taper fitted
jointly to the profile's quadrilateral and the body's outline.

A small or nearly edge-on rectangle's vanishing points are noise
(:func:`recognition.modeling.profile_fit.rectangle_from_quad`), and they ignore the body
entirely; :func:`fit_box` instead fits the end face's pose and size, the box's length and
its far end's scale so that the projected box outlines the masks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics
from recognition.modeling.profile_fit import (
    REFERENCE_DEPTH,
    Rect3D,
    crack_points,
    mask_outline,
    rect_corners,
    rectangle_from_quad,
    rodrigues,
)

__all__ = [
    "ACROSS_NFEV",
    "BOX_FIT_PX",
    "BOX_LOG_TAPER",
    "BOX_STARTS",
    "N_PARAMS",
    "SCREEN_NFEV",
    "box_residuals_across",
    "fit_box",
]

#: The box fit works on the masks at this resolution at most (long side of their crop).
BOX_FIT_PX = 128
#: Rotation (3), centre shift in the image (2), log width, height, length, far-end taper.
N_PARAMS = 9
#: The far end's scale stays within a factor of 4 of the face's (a box is no pyramid).
BOX_LOG_TAPER = (-math.log(4.0), math.log(4.0))
#: This many of the best-scoring starts get a short descent (this many evaluations);
#: the best of them is then fitted to convergence.
BOX_STARTS = 3
SCREEN_NFEV = 8
#: Across trial cameras (:func:`box_residuals_across`) each camera's fit is this short a
#: descent from its neighbour's.
ACROSS_NFEV = 8
#: The relative step of the box fit's forward differences (least squares' ``diff_step``).
DIFF_STEP = 1e-3


def _rect_is_sane(rect: Rect3D, quad: np.ndarray, k: Intrinsics) -> bool:
    """A rectangle from vanishing points is garbage when the quadrilateral is tiny or seen
    edge-on: behind the camera, a needle, or not projecting back onto its quadrilateral."""
    if not (np.all(np.isfinite(rect.centre)) and rect.centre[2] > 0 and min(rect.width, rect.height) > 0):
        return False
    if max(rect.width, rect.height) > 30 * min(rect.width, rect.height):
        return False
    corners = rect_corners(rect)
    if np.any(corners[:, 2] <= 0):
        return False
    side = max(float(np.ptp(quad[:, 0])), float(np.ptp(quad[:, 1])), 1.0)
    err = np.min([np.abs(k.project(np.roll(corners, s, axis=0)) - quad).max() for s in range(4)])
    return bool(err < 0.35 * side)


def _outline_residuals(poly: np.ndarray, outline: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Two-sided distances (pixels) between a closed polygon and a mask's outline: the
    outline's distance transform (``dist``, sampled at half pixels) read along the
    polygon, and each outline point's distance to the polygon. Smooth in the polygon's
    corners, unlike an IoU."""
    return _outline_residuals_many([poly], outline, dist)[0]


def _outline_residuals_many(
    polys: list[np.ndarray], outline: np.ndarray, dist: np.ndarray, n_samples: int = 32
) -> np.ndarray:
    """:func:`_outline_residuals` of each of ``polys`` (rows), computed together: the box
    fit's Jacobian asks for ten at a time, and at these sizes numpy's per-call overhead
    is most of the cost. Polygons with fewer corners are padded with their last corner
    repeated, which adds edges of no length: no sample falls on them and their distances
    are the corner's, so each row is the polygon's own, to the bit."""
    m, most = len(polys), max(len(p) for p in polys)
    poly = np.empty((m, most, 2))
    for i, p in enumerate(polys):
        poly[i, : len(p)] = p
        poly[i, len(p) :] = p[-1]
    d = np.concatenate([poly[:, 1:], poly[:, :1]], axis=1) - poly
    dx, dy = d[:, :, 0], d[:, :, 1]
    lengths = np.sqrt(dx * dx + dy * dy)
    cum = np.concatenate([np.zeros((m, 1)), np.cumsum(lengths, axis=1)], axis=1)
    t = np.arange(n_samples)[None, :] * (cum[:, -1:] / n_samples)
    j = np.minimum((cum[:, None, :] <= t[:, :, None]).sum(axis=2) - 1, most - 1)  # searchsorted, side right
    rows = np.arange(m)[:, None]
    frac = (t - cum[rows, j]) / np.maximum(lengths[rows, j], 1e-12)
    on_poly = poly[rows, j] + frac[:, :, None] * d[rows, j]
    h, w = dist.shape
    x = np.minimum(np.maximum(2 * on_poly[:, :, 0], 0), w - 1.001)  # ``dist`` is sampled at half pixels
    y = np.minimum(np.maximum(2 * on_poly[:, :, 1], 0), h - 1.001)
    xi, yi = x.astype(int), y.astype(int)
    fx, fy = x - xi, y - yi
    flat, at = dist.ravel(), yi * w + xi
    fwd = (flat[at] * (1 - fx) + flat[at + 1] * fx) * (1 - fy) + (flat[at + w] * (1 - fx) + flat[at + w + 1] * fx) * fy
    wx = outline[None, :, 0:1] - poly[:, None, :, 0]
    wy = outline[None, :, 1:2] - poly[:, None, :, 1]
    dxs, dys, l2 = dx[:, None, :], dy[:, None, :], (lengths * lengths)[:, None, :]
    tt = np.minimum(np.maximum((wx * dxs + wy * dys) / np.maximum(l2, 1e-12), 0), 1)
    gx, gy = wx - tt * dxs, wy - tt * dys
    bwd = np.sqrt((gx * gx + gy * gy).min(axis=2))
    return np.concatenate([fwd / math.sqrt(n_samples), bwd / math.sqrt(len(outline))], axis=1)


def _iou(canvas: np.ndarray, poly: np.ndarray, target: np.ndarray, n_target: int) -> float:
    """IoU of a convex polygon (int32 corners, 2 fractional bits) with a boolean mask of
    ``n_target`` pixels, the polygon rasterized into ``canvas`` (scratch, overwritten)."""
    import cv2

    canvas[:] = 0
    cv2.fillConvexPoly(canvas, poly, 1, lineType=cv2.LINE_8, shift=2)
    filled = canvas.view(bool)
    inter = int(np.count_nonzero(filled & target))
    return inter / max(int(np.count_nonzero(filled)) + n_target - inter, 1)


def _polygon_area(poly: np.ndarray) -> float:
    """A closed polygon's area (shoelace formula)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]))


def _crack_outline(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mask's boundary as the cracks between inside and outside pixels (where a
    filled polygon's edge lies, half a pixel out from the boundary pixels' centres),
    and the distance to it, sampled at half pixels."""
    from scipy.ndimage import distance_transform_edt

    ch, cw = m.shape
    line = crack_points(m)
    edge = np.ones((2 * ch + 1, 2 * cw + 1), bool)
    xi = np.clip(np.round(2 * line[:, 0]).astype(int), 0, 2 * cw)
    yi = np.clip(np.round(2 * line[:, 1]).astype(int), 0, 2 * ch)
    edge[yi, xi] = False
    if len(line) > 64:
        line = line[np.linspace(0, len(line) - 1, 64).astype(int)]
    return line, 0.5 * distance_transform_edt(edge)


def _box_pose(x: np.ndarray, k: Intrinsics, r0: np.ndarray, c2: np.ndarray, z: float, w0: float, h0: float, l0: float):
    """The box at parameters ``x`` about a start (rotation ``r0``, image centre ``c2`` at
    depth ``z``, sizes ``w0``, ``h0``, ``l0``): its face's centre, axes u, v, normal n,
    width, height, the box's length and the far end's scale."""
    r = _box_rotation(x, r0)
    u, v, n = r[:, 0], r[:, 1], r[:, 2]  # r0's columns are u, v and u x v
    return _box_centre(x, k, c2, z), u, v, n, *_box_sizes(x, w0, h0, l0)


def _box_rotation(x: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """The face's axes (columns u, v, u x v) at parameters ``x``: ``r0`` turned by ``x[:3]``."""
    return rodrigues(x[:3]) @ r0


def _box_centre(x: np.ndarray, k: Intrinsics, c2: np.ndarray, z: float) -> np.ndarray:
    """The face's centre at parameters ``x``: the pixel ``c2`` shifted by ``x[3:5]``, at depth ``z``."""
    return k.ray((c2 + x[3:5])[None])[0] * z


def _box_sizes(x: np.ndarray, w0: float, h0: float, l0: float) -> tuple[float, float, float, float]:
    """The face's width and height, the box's length and the far end's scale at parameters ``x``."""
    w, h, length = w0 * math.exp(x[5]), h0 * math.exp(x[6]), l0 * math.exp(x[7])
    return w, h, length, math.exp(float(np.clip(x[8], *BOX_LOG_TAPER)))


@dataclass(frozen=True, eq=False)
class _BoxTarget:
    """What a box is fitted to: the face's and the body's masks cropped around the body
    and shrunk to at most :data:`BOX_FIT_PX` (crop origin ``x0``, ``y0``, scale ``s``),
    with their pixel counts, crack outlines, distance maps, areas and perimeters."""

    k: Intrinsics
    z0: float
    x0: int
    y0: int
    s: float
    prof: np.ndarray
    body: np.ndarray
    n_prof: int
    n_body: int
    canvas: np.ndarray  # scratch raster for :func:`_iou`
    prof_line: np.ndarray
    prof_dist: np.ndarray
    body_line: np.ndarray
    body_dist: np.ndarray
    prof_area: float
    prof_perim: float
    body_area: float
    body_perim: float

    @classmethod
    def of(cls, profile: np.ndarray, union: np.ndarray, k: Intrinsics, depth: float) -> _BoxTarget:
        """The target for a profile mask and its body's mask (raises on a tiny body)."""
        import cv2

        whole = union | profile
        ys, xs = np.nonzero(whole)
        if len(xs) < 8:
            raise BadInputError("profile", "body too small to fit a box")
        pad = 4
        x0, y0 = max(int(xs.min()) - pad, 0), max(int(ys.min()) - pad, 0)
        x1, y1 = min(int(xs.max()) + pad + 1, union.shape[1]), min(int(ys.max()) + pad + 1, union.shape[0])
        s = min(1.0, BOX_FIT_PX / max(x1 - x0, y1 - y0))
        cw, ch = max(int(round((x1 - x0) * s)), 1), max(int(round((y1 - y0) * s)), 1)
        prof_c = cv2.resize(profile[y0:y1, x0:x1].astype(np.uint8), (cw, ch), interpolation=cv2.INTER_AREA) > 0
        body_c = cv2.resize(whole[y0:y1, x0:x1].astype(np.uint8), (cw, ch), interpolation=cv2.INTER_AREA) > 0
        prof_line, prof_dist = _crack_outline(prof_c)
        body_line, body_dist = _crack_outline(body_c)
        # Outline distances cannot tell a thin sliver's thickness (both edges are near either
        # way); the area can: the difference over the perimeter is the mean offset in pixels.
        return cls(
            k,
            depth,
            x0,
            y0,
            s,
            prof_c,
            body_c,
            max(int(prof_c.sum()), 1),
            max(int(body_c.sum()), 1),
            np.zeros((ch, cw), np.uint8),
            prof_line,
            prof_dist,
            body_line,
            body_dist,
            float(prof_c.sum()),
            max(float(len(mask_outline(prof_c))), 1.0),
            float(body_c.sum()),
            max(float(len(mask_outline(body_c))), 1.0),
        )

    def corners(self, x: np.ndarray, *args) -> np.ndarray | None:
        """The box's eight corners in crop pixels (end face first), or None if invalid."""
        return self.corners_many([x], *args)[0]

    def corners_many(self, xs: list[np.ndarray], *args) -> list[np.ndarray | None]:
        """:meth:`corners` at each of ``xs``: a Jacobian's evaluations differ in one
        parameter each, so their rotations and centres (:func:`_box_pose`'s) are computed
        once per distinct value, and the corners of all of them together."""
        r0, c2, z, w0, h0, l0 = args
        rotations: dict[bytes, np.ndarray] = {}
        centres: dict[bytes, np.ndarray] = {}
        rot, cen, sizes = [], [], []
        for x in xs:
            kr, kc = x[:3].tobytes(), x[3:5].tobytes()
            if kr not in rotations:
                rotations[kr] = _box_rotation(x, r0)
            if kc not in centres:
                centres[kc] = _box_centre(x, self.k, c2, z)
            rot.append(rotations[kr])
            cen.append(centres[kc])
            sizes.append(_box_sizes(x, w0, h0, l0))
        r, c, (w, h, length, taper) = np.array(rot), np.array(cen), np.array(sizes).T
        u, v, n = r[:, :, 0], r[:, :, 1], r[:, :, 2]  # r0's columns are u, v and u x v
        hu, hv = (0.5 * w)[:, None] * u, (0.5 * h)[:, None] * v  # as _corner_offsets, for each
        corner = np.stack([-hu - hv, hu - hv, hu + hv, -hu + hv], axis=1)
        pts = np.concatenate(
            [c[:, None] + corner, (c - n * length[:, None])[:, None] + taper[:, None, None] * corner], axis=1
        )
        bad = np.any(pts[:, :, 2] <= 1e-6 * self.z0, axis=1) | (np.einsum("ij,ij->i", n, c) > 0)
        px = self.k.fx * pts[:, :, 0] / pts[:, :, 2] + self.k.cx  # as Intrinsics.project
        py = self.k.fy * pts[:, :, 1] / pts[:, :, 2] + self.k.cy
        proj = (np.stack([px, py], axis=2) - [self.x0, self.y0]) * self.s
        return [None if b else p for b, p in zip(bad, proj)]

    def cost(self, x: np.ndarray, *args) -> float:
        """(1 - IoU) of the end face with the profile plus (1 - IoU) of the box's outline
        with the body; 4 for an invalid box."""
        import cv2

        p = self.corners(x, *args)
        if p is None:
            return 4.0
        q = np.round(p * 4).astype(np.int32)  # 2 fractional bits
        return (1 - _iou(self.canvas, q[:4], self.prof, self.n_prof)) + (
            1 - _iou(self.canvas, cv2.convexHull(q), self.body, self.n_body)
        )

    def residuals(self, x: np.ndarray, *args) -> np.ndarray:
        """The least-squares residuals: outline distances of face and box, and their area
        errors over the perimeter."""
        return self.residuals_many([x], *args)[0]

    def residuals_many(self, xs: list[np.ndarray], *args) -> np.ndarray:
        """:meth:`residuals` at each of ``xs`` (rows), their outline distances computed
        together (:func:`_outline_residuals_many`)."""
        import cv2

        n_out = 2 * 32 + len(self.prof_line) + len(self.body_line) + 2
        out = np.full((len(xs), n_out), 1e3)  # behind the camera or seen from behind: far off, but finite
        faces, hulls, areas, valid = [], [], [], []
        for i, p in enumerate(self.corners_many(xs, *args)):
            if p is None:
                continue
            hull = cv2.convexHull(p.astype(np.float32))[:, 0, :].astype(float)
            faces.append(p[:4])
            hulls.append(hull)
            areas.append(
                [
                    (_polygon_area(p[:4]) - self.prof_area) / self.prof_perim,
                    (_polygon_area(hull) - self.body_area) / self.body_perim,
                ]
            )
            valid.append(i)
        if valid:
            out[valid] = np.concatenate(
                [
                    _outline_residuals_many(faces, self.prof_line, self.prof_dist),
                    _outline_residuals_many(hulls, self.body_line, self.body_dist),
                    np.array(areas),
                ],
                axis=1,
            )
        return out

    def jacobian(self, x: np.ndarray, *args) -> np.ndarray:
        """The residuals' forward-difference Jacobian at ``x``, as least squares forms it
        with ``diff_step`` :data:`DIFF_STEP` (the same steps, and so the same numbers), its
        ten evaluations computed together (:meth:`residuals_many`)."""
        sign = np.where(x >= 0, 1.0, -1.0)
        step = DIFF_STEP * sign * np.abs(x)
        tiny = np.finfo(float).eps ** 0.5 * sign * np.maximum(1.0, np.abs(x))
        step = np.where((x + step) - x == 0, tiny, step)
        moved = []
        for i in range(len(x)):
            xi = x.copy()
            xi[i] = x[i] + step[i]
            moved.append(xi)
        f = self.residuals_many([x, *moved], *args)
        dx = np.array([moved[i][i] - x[i] for i in range(len(x))])  # exactly representable
        return ((f[1:] - f[0]) / dx[:, None]).T


def _towards_body(
    c2: np.ndarray, profile: np.ndarray, union: np.ndarray, k: Intrinsics, z0: float, side: float
) -> tuple[np.ndarray, float]:
    """The unit image direction from the face's centre ``c2`` towards the body's mass
    beyond the face (which way the box runs), and a first guess of the box's length."""
    byx, bxx = np.nonzero(union & ~profile)
    if len(bxx):
        mass = np.array([bxx.mean(), byx.mean()])
        to_body = mass + 0.5 - c2
        length0 = float(np.linalg.norm(mass - c2)) * 2 * z0 / k.f
    else:
        to_body, length0 = np.array([0.0, 1.0]), side * z0 / k.f
    if np.linalg.norm(to_body) < 1e-9:
        to_body = np.array([0.0, 1.0])
    return to_body / np.linalg.norm(to_body), length0


def _tilted_starts(
    c2: np.ndarray, ray_c: np.ndarray, to_body: np.ndarray, k: Intrinsics, z0: float, side: float
) -> list[tuple[np.ndarray, float, float]]:
    """Starting faces (rotation, width, height) tilted 15-75 degrees from the view ray
    towards the body, each at three turns about its normal."""
    view = -ray_c / np.linalg.norm(ray_c)  # towards the camera
    # In 3D, the image direction towards the body at the profile's depth.
    down = k.ray((c2 + to_body)[None])[0] * z0 - ray_c * z0
    down -= (down @ view) * view
    down /= max(np.linalg.norm(down), 1e-12)
    width0 = side * z0 / k.f
    starts = []
    for tilt in (15.0, 35.0, 55.0, 75.0):
        t = math.radians(tilt)
        n = math.cos(t) * view - math.sin(t) * down  # leaning away from the body: -n runs into it
        u = np.cross(n, down)
        u /= np.linalg.norm(u)
        for spin in (0.0, 30.0, 60.0):  # the face's edges turned about its normal
            r = rodrigues(n * math.radians(spin)) @ np.column_stack([u, np.cross(n, u), n])
            starts.append((r, width0, width0 * 0.5))
    return starts


def _start_args(
    quad: np.ndarray, profile: np.ndarray, union: np.ndarray, k: Intrinsics, depth: float, side: float
) -> list[tuple]:
    """Every start's fixed arguments ``(r0, c2, z0, w0, h0, l0)`` of :func:`_box_pose`:
    the vanishing-point rectangle where it is sane, then the tilted faces."""
    c2 = quad.mean(axis=0)
    z0 = depth
    ray_c = k.ray(c2[None])[0]
    to_body, length0 = _towards_body(c2, profile, union, k, z0, side)
    starts = []
    try:
        rect0 = rectangle_from_quad(quad, k, depth)
    except BadInputError:  # a degenerate quadrilateral: the tilted starts below remain
        rect0 = None
    if rect0 is not None and _rect_is_sane(rect0, quad, k):
        starts.append((np.column_stack([rect0.u, rect0.v, rect0.normal]), rect0.width, rect0.height))
    starts.extend(_tilted_starts(c2, ray_c, to_body, k, z0, side))
    return [(r0, c2, z0, max(w0, 1e-6), max(h0, 1e-6), max(length0, 1e-6)) for r0, w0, h0 in starts]


def _descend(target: _BoxTarget, x0: np.ndarray, args: tuple, nfev: int, x_scale: np.ndarray) -> np.ndarray:
    """At most ``nfev`` evaluations of least squares on the target's residuals from ``x0``."""
    from scipy.optimize import least_squares

    return least_squares(
        target.residuals,
        x0,
        jac=target.jacobian,
        args=args,
        method="trf",
        max_nfev=nfev,
        ftol=1e-3,
        xtol=1e-3,
        x_scale=x_scale,
    ).x


def _x_scale(side: float) -> np.ndarray:
    """The box parameters' typical steps (rotation, centre shift in pixels of a ``side``-
    sized face, log sizes, log taper): least squares' ``x_scale``."""
    return np.array([0.1, 0.1, 0.1, side, side, 0.2, 0.2, 0.2, 0.1])


def _best_descent(target: _BoxTarget, scored: list[tuple[float, tuple]], side: float) -> tuple[np.ndarray, tuple]:
    """The best parameters and start from starts sorted by cost: a short descent from
    each of the best :data:`BOX_STARTS`, then the best of those (or of the undescended
    starts) descended to the end, kept only where it lowers the cost."""
    best_x, best_args, best_cost = np.zeros(N_PARAMS), scored[0][1], scored[0][0]
    x_scale = _x_scale(side)
    # Most boxes need more than one start, and a few steps tell the starts apart.
    for _, args in scored[:BOX_STARTS]:
        x = _descend(target, np.zeros(N_PARAMS), args, SCREEN_NFEV, x_scale)
        c_fit = target.cost(x, *args)
        if c_fit < best_cost:
            best_x, best_args, best_cost = x, args, c_fit
    x = _descend(target, best_x, best_args, 40, x_scale)
    c_fit = target.cost(x, *best_args)
    if c_fit < best_cost:
        best_x, best_cost = x, c_fit
    return best_x, best_args


def _fit_from_starts(target: _BoxTarget, quad: np.ndarray, profile: np.ndarray, union: np.ndarray, depth: float):
    """The best parameters and start for ``target`` (:func:`fit_box`'s search), and the
    scale ``side`` of its centre shift."""
    side = max(float(np.ptp(quad[:, 0])), float(np.ptp(quad[:, 1])), 2.0)
    scored = [
        (target.cost(np.zeros(N_PARAMS), *args), args)
        for args in _start_args(quad, profile, union, target.k, depth, side)
    ]
    scored.sort(key=lambda t: t[0])
    return (*_best_descent(target, scored, side), side)


def box_residuals_across(
    quad: np.ndarray,
    profile: np.ndarray,
    union: np.ndarray,
    cameras: list[Intrinsics],
    start: int,
    margin: float = math.inf,
) -> np.ndarray:
    """The box fit's sum of squared residuals (:meth:`_BoxTarget.residuals`, crop pixels
    squared) at each of ``cameras``, which differ in their focal length only.

    The box is fitted in full at ``cameras[start]``; each camera beyond it, outwards
    either way, starts from its neighbour's fit for a descent of :data:`ACROSS_NFEV`
    evaluations. Fitted afresh at each camera, the boxes jump between local minima and
    the residuals with them; carried along, they change smoothly with the focal length,
    and where the box's far end shows, they are least near the true one (its edges run
    to the end face's vanishing points, which fix the focal length with the face's right
    angles). Once a camera's residual exceeds the least so far by ``margin``, the cameras
    beyond it that way are not fitted and get its residual. Raises BadInputError on a
    body too small to fit."""
    target = _BoxTarget.of(profile, union, cameras[start], REFERENCE_DEPTH)
    x0, args, side = _fit_from_starts(target, quad, profile, union, REFERENCE_DEPTH)
    x_scale = _x_scale(side)
    out = np.empty(len(cameras))
    out[start] = float(np.sum(target.residuals(x0, *args) ** 2))
    least = out[start]
    for step in (1, -1):  # outwards, each way
        x, i = x0, start + step
        while 0 <= i < len(cameras):
            at = replace(target, k=cameras[i])  # the masks' crop is the same at every camera
            x = _descend(at, x, args, ACROSS_NFEV, x_scale)
            out[i] = float(np.sum(at.residuals(x, *args) ** 2))
            least = min(least, out[i])
            if out[i] > least + margin:  # the rest that way is no likelier: not fitted
                if step > 0:
                    out[i + 1 :] = out[i]
                else:
                    out[:i] = out[i]
                break
            i += step
    return out


def fit_box(
    quad: np.ndarray, profile: np.ndarray, union: np.ndarray, k: Intrinsics, depth: float = REFERENCE_DEPTH
) -> tuple[Rect3D, float, float]:
    """A straight, possibly tapered box whose end face is the profile.

    The vanishing points of a small or nearly edge-on quadrilateral are noise, and they
    ignore the body entirely. A box's outline (a frustum's too) is the convex hull of its
    eight projected corners, so the rectangle's pose and size, the box's length and its
    far end's scale are fitted together (9 parameters) so that the projected end face
    outlines the profile mask and the projected box outlines the body. The fit is least
    squares on two-sided outline distances, which are smooth where an IoU is a staircase;
    the starts are chosen, and the result judged, by (1 - IoU) of face and box. The
    centre's depth stays fixed (a single view fixes scale only up to the camera centre),
    and the body runs from the face away from the camera (along -normal).

    Starts: the vanishing-point rectangle where it is sane, and rectangles tilted 15-75
    degrees from the view ray towards the body, each at three turns about its normal;
    the best three get a short descent, and the best of those the full one.
    Returns the rectangle, the box's length (same units) and the far end's scale.
    """
    target = _BoxTarget.of(profile, union, k, depth)
    best_x, best_args, _ = _fit_from_starts(target, quad, profile, union, depth)
    c, u, v, _, w, h, length, taper = _box_pose(best_x, k, *best_args)
    return Rect3D(c, u, v, float(w), float(h)), float(length), float(taper)
