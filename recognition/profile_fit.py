"""Profile fitting (paper §5.2): a 3D circle or rectangle from its mask under perspective.

The camera is a pinhole at the origin looking down +z (OpenCV axes), principal point at
the image centre, focal ``f`` in pixels. A single view fixes a shape only up to scale
about the camera centre, so every profile is placed with its centre at depth
``REFERENCE_DEPTH``; :mod:`recognition.modeling` rescales the model at the end.

* **Circle**: the mask's boundary is fitted by an ellipse; the ellipse and the camera
  centre span a cone ``Q = K^T M K``, and a plane cuts that cone in a circle for exactly
  two normals, given in closed form by ``Q``'s eigen-decomposition; the circle's centre
  lies along ``Q^-1 n``. The paper reaches the same circle by Levenberg-Marquardt from a
  PCA start; the closed form is exact for a clean ellipse and costs microseconds. Which
  of the two normals is right is decided in :mod:`recognition.modeling`, by the body the
  profile caps.
* **Rectangle**: the mask's outline is reduced to a quadrilateral; its two vanishing
  points give the rectangle's edge directions (and, when both are finite, the focal
  length, since the directions must be orthogonal); the corners are the rays' hits on the
  plane, snapped to a true rectangle.
* **Box**: when the rectangle caps a straight cuboid body, :func:`fit_box` fits the
  rectangle, the box's length and its taper together to the outlines of the face and the
  whole body (a small or edge-on face's vanishing points are noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import BadInputError

__all__ = [
    "REFERENCE_DEPTH",
    "Intrinsics",
    "Ellipse",
    "Circle3D",
    "Rect3D",
    "fit_ellipse",
    "circle_candidates",
    "fit_quad",
    "rectangle_from_quad",
    "focal_from_quad",
    "fit_box",
    "rect_corners",
    "mask_outline",
]

REFERENCE_DEPTH = 1000.0


@dataclass(frozen=True)
class Intrinsics:
    f: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.f, 0, self.cx], [0, self.f, self.cy], [0, 0, 1.0]])

    def project(self, pts: np.ndarray) -> np.ndarray:
        """(n, 3) camera frame -> (n, 2) pixels (x right, y down)."""
        pts = np.atleast_2d(pts)
        return np.column_stack([self.f * pts[:, 0] / pts[:, 2] + self.cx, self.f * pts[:, 1] / pts[:, 2] + self.cy])

    def ray(self, px: np.ndarray) -> np.ndarray:
        """(n, 2) pixels -> (n, 3) ray directions with z = 1."""
        px = np.atleast_2d(px)
        return np.column_stack([(px[:, 0] - self.cx) / self.f, (px[:, 1] - self.cy) / self.f, np.ones(len(px))])


@dataclass(frozen=True)
class Ellipse:
    """An image ellipse: centre (x, y), semi-axes a >= b, angle of a (radians), conic M."""

    centre: np.ndarray
    a: float
    b: float
    angle: float
    conic: np.ndarray

    @classmethod
    def from_params(cls, centre: np.ndarray, a: float, b: float, angle: float) -> Ellipse:
        """The ellipse ``|R(angle)^T (p - centre) / (a, b)| = 1`` with its conic matrix."""
        c, s = math.cos(angle), math.sin(angle)
        R = np.array([[c, -s], [s, c]])
        A2 = R @ np.diag([1 / a**2, 1 / b**2]) @ R.T
        centre = np.asarray(centre, dtype=float)
        M = np.zeros((3, 3))
        M[:2, :2] = A2
        M[:2, 2] = M[2, :2] = -A2 @ centre
        M[2, 2] = centre @ A2 @ centre - 1
        return cls(centre, float(a), float(b), float(angle), M)


@dataclass(frozen=True)
class Circle3D:
    """A circle in the camera frame; ``normal`` faces the camera (the visible side)."""

    centre: np.ndarray
    normal: np.ndarray
    radius: float


@dataclass(frozen=True)
class Rect3D:
    """A rectangle in the camera frame: centre, unit edge directions ``u``, ``v`` (u x v =
    normal, facing the camera), full edge lengths ``width`` (along u) and ``height``."""

    centre: np.ndarray
    u: np.ndarray
    v: np.ndarray
    width: float
    height: float

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.u, self.v)


def mask_outline(mask: np.ndarray) -> np.ndarray:
    """Boundary points (n, 2) as (x, y) pixel coordinates of the mask's outer contour."""
    import cv2

    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=len)[:, 0, :].astype(float)
    return c + 0.5  # pixel centres


def fit_ellipse(mask: np.ndarray, where: str) -> Ellipse:
    """Least-squares ellipse through the mask outline (raises on a degenerate profile)."""
    import cv2

    pts = mask_outline(mask)
    if len(pts) < 8:
        raise BadInputError(where, "profile too small to fit an ellipse")
    (x, y), (d1, d2), ang = cv2.fitEllipseDirect(pts.astype(np.float32))
    a, b = max(d1, d2) / 2, min(d1, d2) / 2
    theta = math.radians(ang) + (0 if d1 >= d2 else math.pi / 2)
    if b < 0.75 or b / max(a, 1e-9) < 0.02:
        raise BadInputError(where, f"profile is too thin to fit an ellipse ({2 * a:.0f} x {2 * b:.1f} px)")
    return Ellipse.from_params(np.array([x, y]), a, b, theta)


def circle_candidates(ellipse: Ellipse, k: Intrinsics, depth: float = REFERENCE_DEPTH) -> list[Circle3D]:
    """The two 3D circles (centre at ``depth``) whose image is ``ellipse``."""
    Q = k.K.T @ ellipse.conic @ k.K
    w, V = np.linalg.eigh(Q)
    if (w > 0).sum() == 1:
        w = -w
    order = np.argsort(-w)
    w, V = w[order], V[:, order]
    l1, l2, l3 = w
    out = []
    for sign in (1.0, -1.0):
        n = V @ np.array([sign * math.sqrt(max(l1 - l2, 0) / (l1 - l3)), 0.0, math.sqrt(max(l2 - l3, 0) / (l1 - l3))])
        n /= np.linalg.norm(n)
        c = np.linalg.solve(Q, n)
        c = c / c[2] * depth
        if n @ c > 0:  # face the camera
            n = -n
        # Radius: the ray through an ellipse point meets the plane at radius r.
        edge = ellipse.centre + ellipse.a * np.array([math.cos(ellipse.angle), math.sin(ellipse.angle)])
        ray = k.ray(edge[None])[0]
        hit = ray * (n @ c) / (n @ ray)
        out.append(Circle3D(c, n, float(np.linalg.norm(hit - c))))
    return out


def fit_quad(mask: np.ndarray, where: str) -> np.ndarray:
    """The mask outline reduced to 4 corners (4, 2), counter-clockwise in the image."""
    import cv2

    pts = mask_outline(mask).astype(np.float32)
    if len(pts) < 8:
        raise BadInputError(where, "profile too small to fit a quadrilateral")
    hull = cv2.convexHull(pts)
    peri = cv2.arcLength(hull, True)
    quad = None
    for eps in np.linspace(0.01, 0.2, 40):
        approx = cv2.approxPolyDP(hull, eps * peri, True)
        if len(approx) == 4:
            quad = approx[:, 0, :].astype(float)
            break
        if len(approx) < 4:
            break
    if quad is None:
        rect = cv2.minAreaRect(pts)
        quad = cv2.boxPoints(rect).astype(float)
    centre = quad.mean(axis=0)
    ang = np.arctan2(quad[:, 1] - centre[1], quad[:, 0] - centre[0])
    quad = quad[np.argsort(ang)]
    return _refine_quad(quad, pts.astype(float))


def _refine_quad(quad: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Fit each side to the outline points nearest it (total least squares) and take the
    sides' intersections as corners: approxPolyDP corners sit on the pixel staircase."""
    lines = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-9:
            return quad
        d /= length
        n = np.array([-d[1], d[0]])
        t = (outline - a) @ d
        near = (np.abs((outline - a) @ n) < max(2.0, 0.05 * length)) & (t > 0.15 * length) & (t < 0.85 * length)
        if near.sum() < 3:
            lines.append((a, d))
            continue
        p = outline[near]
        c = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - c)
        lines.append((c, vt[0]))
    out = []
    for i in range(4):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        m = np.array([d1, -d2]).T
        if abs(np.linalg.det(m)) < 1e-9:
            out.append(quad[i])
            continue
        t = np.linalg.solve(m, p2 - p1)
        out.append(p1 + t[0] * d1)
    return np.array(out)


def _vanishing(p0, p1, q0, q1) -> np.ndarray:
    """Homogeneous intersection of lines p0p1 and q0q1."""
    l1 = np.cross([*p0, 1.0], [*p1, 1.0])
    l2 = np.cross([*q0, 1.0], [*q1, 1.0])
    return np.cross(l1, l2)


def focal_from_quad(quad: np.ndarray, cx: float, cy: float) -> float | None:
    """Focal length from a rectangle's image, when both vanishing points are finite and
    on opposite sides of the principal point (f^2 = -(v1 - c) . (v2 - c))."""
    v1 = _vanishing(quad[0], quad[1], quad[3], quad[2])
    v2 = _vanishing(quad[1], quad[2], quad[0], quad[3])
    if abs(v1[2]) < 1e-9 or abs(v2[2]) < 1e-9:
        return None
    a = v1[:2] / v1[2] - [cx, cy]
    b = v2[:2] / v2[2] - [cx, cy]
    f2 = -float(a @ b)
    return math.sqrt(f2) if f2 > 0 else None


def rectangle_from_quad(quad: np.ndarray, k: Intrinsics, depth: float = REFERENCE_DEPTH) -> Rect3D:
    """The 3D rectangle (centre at ``depth``) best matching the image quadrilateral."""
    Kinv = np.linalg.inv(k.K)
    dirs = []
    for (a0, a1), (b0, b1) in (((0, 1), (3, 2)), ((1, 2), (0, 3))):
        v = _vanishing(quad[a0], quad[a1], quad[b0], quad[b1])
        d = Kinv @ v if abs(v[2]) > 1e-9 * np.abs(v).max() else np.array([v[0], v[1], 0.0])
        if not np.linalg.norm(d) > 1e-12:
            raise BadInputError("profile", "the quadrilateral is degenerate (two corners coincide)")
        d = d / np.linalg.norm(d)
        # Orient along the image edge a0 -> a1.
        e = quad[a1] - quad[a0]
        probe = k.project(np.array([[0, 0, depth], [0, 0, depth]]) + np.array([[0, 0, 0], d * depth * 1e-3]))
        if (probe[1] - probe[0]) @ e < 0:
            d = -d
        dirs.append(d)
    u, v = dirs
    # Orthogonalize symmetrically (the vanishing points are noisy).
    bis, dif = u + v, u - v
    bis /= np.linalg.norm(bis)
    dif /= np.linalg.norm(dif)
    u, v = (bis + dif) / math.sqrt(2), (bis - dif) / math.sqrt(2)
    n = np.cross(u, v)
    rays = k.ray(quad)
    centre_ray = k.ray(quad.mean(axis=0)[None])[0]
    c = centre_ray * depth
    hits = rays * ((n @ c) / (rays @ n))[:, None]
    centre = hits.mean(axis=0)
    width = 0.5 * (np.linalg.norm(hits[1] - hits[0]) + np.linalg.norm(hits[2] - hits[3]))
    height = 0.5 * (np.linalg.norm(hits[2] - hits[1]) + np.linalg.norm(hits[3] - hits[0]))
    if n @ centre > 0:  # face the camera: swap so u x v points at it
        u, v, width, height = v, u, height, width
    return Rect3D(centre, u, v, float(width), float(height))


# ----------------------------------------------------------------------------- boxes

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


def _rotation(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation by angle |w| about w."""
    t = float(np.linalg.norm(w))
    if t < 1e-12:
        return np.eye(3)
    x, y, z = w / t
    kx = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx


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


def _corner_offsets(u: np.ndarray, v: np.ndarray, width: float, height: float) -> np.ndarray:
    """A rectangle's corners (4, 3) about its centre, counter-clockwise about u x v."""
    hu, hv = 0.5 * width * u, 0.5 * height * v
    return np.array([-hu - hv, hu - hv, hu + hv, -hu + hv])


def rect_corners(rect: Rect3D) -> np.ndarray:
    """The four corners (4, 3), counter-clockwise about the normal."""
    return rect.centre + _corner_offsets(rect.u, rect.v, rect.width, rect.height)


def _outline_residuals(poly: np.ndarray, outline: np.ndarray, dist: np.ndarray, n_samples: int = 32) -> np.ndarray:
    """Two-sided distances (pixels) between a closed polygon and a mask's outline: the
    outline's distance transform (``dist``, sampled at half pixels) read along the
    polygon, and each outline point's distance to the polygon. Smooth in the polygon's
    corners, unlike an IoU."""
    seg_a = poly
    d = np.concatenate([poly[1:], poly[:1]]) - poly
    lengths = np.sqrt((d * d).sum(1))
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    t = np.arange(n_samples) * (cum[-1] / n_samples)
    j = np.minimum(np.searchsorted(cum, t, side="right") - 1, len(poly) - 1)
    frac = (t - cum[j]) / np.maximum(lengths[j], 1e-12)
    on_poly = seg_a[j] + frac[:, None] * d[j]
    h, w = dist.shape
    x = np.clip(2 * on_poly[:, 0], 0, w - 1.001)  # ``dist`` is sampled at half pixels
    y = np.clip(2 * on_poly[:, 1], 0, h - 1.001)
    xi, yi = x.astype(int), y.astype(int)
    fx, fy = x - xi, y - yi
    fwd = (dist[yi, xi] * (1 - fx) + dist[yi, xi + 1] * fx) * (1 - fy) + (dist[yi + 1, xi] * (1 - fx) + dist[yi + 1, xi + 1] * fx) * fy
    wv = outline[:, None, :] - seg_a[None]
    tt = np.clip((wv * d[None]).sum(-1) / np.maximum(lengths * lengths, 1e-12)[None], 0, 1)
    gap = wv - tt[..., None] * d[None]
    bwd = np.sqrt((gap * gap).sum(-1).min(axis=1))
    return np.concatenate([fwd / math.sqrt(len(fwd)), bwd / math.sqrt(len(bwd))])


def fit_box(quad: np.ndarray, profile: np.ndarray, union: np.ndarray, k: Intrinsics, depth: float = REFERENCE_DEPTH) -> tuple[Rect3D, float, float]:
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
    n_prof, n_body = max(int(prof_c.sum()), 1), max(int(body_c.sum()), 1)

    canvas = np.zeros((ch, cw), np.uint8)

    def iou(poly: np.ndarray, target: np.ndarray, n_target: int) -> float:
        canvas[:] = 0
        cv2.fillConvexPoly(canvas, poly, 1, lineType=cv2.LINE_8, shift=2)
        filled = canvas.view(bool)
        inter = int(np.count_nonzero(filled & target))
        return inter / max(int(np.count_nonzero(filled)) + n_target - inter, 1)

    def box(x: np.ndarray, r0: np.ndarray, c2: np.ndarray, z: float, w0: float, h0: float, l0: float):
        r = _rotation(x[:3]) @ r0
        c = k.ray((c2 + x[3:5])[None])[0] * z
        u, v, n = r[:, 0], r[:, 1], r[:, 2]  # r0's columns are u, v and u x v
        w, h, length = w0 * math.exp(x[5]), h0 * math.exp(x[6]), l0 * math.exp(x[7])
        return c, u, v, n, w, h, length, math.exp(float(np.clip(x[8], *BOX_LOG_TAPER)))

    def corners(x, *args) -> np.ndarray | None:
        """The box's eight corners in crop pixels (end face first), or None if invalid."""
        c, u, v, n, w, h, length, taper = box(x, *args)
        corner = _corner_offsets(u, v, w, h)
        pts = np.vstack([c + corner, c - n * length + taper * corner])
        if np.any(pts[:, 2] <= 1e-6 * z0) or n @ c > 0:
            return None
        return (k.project(pts) - [x0, y0]) * s

    def cost(x, *args) -> float:
        p = corners(x, *args)
        if p is None:
            return 4.0
        q = np.round(p * 4).astype(np.int32)  # 2 fractional bits
        return (1 - iou(q[:4], prof_c, n_prof)) + (1 - iou(cv2.convexHull(q), body_c, n_body))

    from scipy.ndimage import distance_transform_edt

    def outline_and_dist(m: np.ndarray):
        """The mask's boundary as the cracks between inside and outside pixels (where a
        filled polygon's edge lies, half a pixel out from the boundary pixels' centres),
        and the distance to it, sampled at half pixels."""
        mp = np.pad(m, 1)
        yh, xh = np.nonzero(mp[:, 1:] != mp[:, :-1])  # crack right of column xh - 1
        yv, xv = np.nonzero(mp[1:, :] != mp[:-1, :])
        line = np.vstack([np.column_stack([xh, yh - 0.5]), np.column_stack([xv - 0.5, yv])])
        edge = np.ones((2 * ch + 1, 2 * cw + 1), bool)
        xi = np.clip(np.round(2 * line[:, 0]).astype(int), 0, 2 * cw)
        yi = np.clip(np.round(2 * line[:, 1]).astype(int), 0, 2 * ch)
        edge[yi, xi] = False
        if len(line) > 64:
            line = line[np.linspace(0, len(line) - 1, 64).astype(int)]
        return line, 0.5 * distance_transform_edt(edge)

    prof_line, prof_dist = outline_and_dist(prof_c)
    body_line, body_dist = outline_and_dist(body_c)

    def area(poly: np.ndarray) -> float:
        x, y = poly[:, 0], poly[:, 1]
        return 0.5 * abs(float(x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0]))

    # Outline distances cannot tell a thin sliver's thickness (both edges are near either
    # way); the area can: the difference over the perimeter is the mean offset in pixels.
    prof_area, prof_perim = float(prof_c.sum()), max(float(len(mask_outline(prof_c))), 1.0)
    body_area, body_perim = float(body_c.sum()), max(float(len(mask_outline(body_c))), 1.0)

    def residuals(x, *args) -> np.ndarray:
        p = corners(x, *args)
        if p is None:  # behind the camera or seen from behind: far off, but finite
            return np.full(2 * 32 + len(prof_line) + len(body_line) + 2, 1e3)
        hull = cv2.convexHull(p.astype(np.float32))[:, 0, :].astype(float)
        areas = [(area(p[:4]) - prof_area) / prof_perim, (area(hull) - body_area) / body_perim]
        return np.concatenate([_outline_residuals(p[:4], prof_line, prof_dist), _outline_residuals(hull, body_line, body_dist), areas])

    # Starts.
    c2 = quad.mean(axis=0)
    z0 = depth
    ray_c = k.ray(c2[None])[0]
    side = max(float(np.ptp(quad[:, 0])), float(np.ptp(quad[:, 1])), 2.0)
    byx, bxx = np.nonzero(union & ~profile)
    if len(bxx):  # the body's mass beyond the face: which way the box runs, and how far
        mass = np.array([bxx.mean(), byx.mean()])
        to_body = mass + 0.5 - c2
        length0 = float(np.linalg.norm(mass - c2)) * 2 * z0 / k.f
    else:
        to_body, length0 = np.array([0.0, 1.0]), side * z0 / k.f
    if np.linalg.norm(to_body) < 1e-9:
        to_body = np.array([0.0, 1.0])
    to_body = to_body / np.linalg.norm(to_body)
    starts = []
    try:
        rect0 = rectangle_from_quad(quad, k, depth)
    except BadInputError:  # a degenerate quadrilateral: the tilted starts below remain
        rect0 = None
    if rect0 is not None and _rect_is_sane(rect0, quad, k):
        starts.append((np.column_stack([rect0.u, rect0.v, rect0.normal]), rect0.width, rect0.height))
    view = -ray_c / np.linalg.norm(ray_c)  # towards the camera
    # In 3D, the image direction towards the body at the profile's depth.
    down = k.ray((c2 + to_body)[None])[0] * z0 - ray_c * z0
    down -= (down @ view) * view
    down /= max(np.linalg.norm(down), 1e-12)
    width0 = side * z0 / k.f
    for tilt in (15.0, 35.0, 55.0, 75.0):
        t = math.radians(tilt)
        n = math.cos(t) * view - math.sin(t) * down  # leaning away from the body: -n runs into it
        u = np.cross(n, down)
        u /= np.linalg.norm(u)
        for spin in (0.0, 30.0, 60.0):  # the face's edges turned about its normal
            r = _rotation(n * math.radians(spin)) @ np.column_stack([u, np.cross(n, u), n])
            starts.append((r, width0, width0 * 0.5))
    scored = []
    for r0, w0, h0 in starts:
        args = (r0, c2, z0, max(w0, 1e-6), max(h0, 1e-6), max(length0, 1e-6))
        scored.append((cost(np.zeros(N_PARAMS), *args), args))
    scored.sort(key=lambda t: t[0])
    best_x, best_args, best_cost = np.zeros(N_PARAMS), scored[0][1], scored[0][0]
    from scipy.optimize import least_squares

    x_scale = np.array([0.1, 0.1, 0.1, side, side, 0.2, 0.2, 0.2, 0.1])

    def descend(x0: np.ndarray, args, nfev: int) -> np.ndarray:
        return least_squares(residuals, x0, args=args, method="trf", diff_step=1e-3, max_nfev=nfev, ftol=1e-3, xtol=1e-3, x_scale=x_scale).x

    # A short descent from each of the best starts, then the best of those to the end:
    # most boxes need more than one start, and a few steps tell the starts apart.
    for _, args in scored[:BOX_STARTS]:
        x = descend(np.zeros(N_PARAMS), args, SCREEN_NFEV)
        c_fit = cost(x, *args)
        if c_fit < best_cost:
            best_x, best_args, best_cost = x, args, c_fit
    x = descend(best_x, best_args, 40)
    c_fit = cost(x, *best_args)
    if c_fit < best_cost:
        best_x, best_cost = x, c_fit
    c, u, v, _, w, h, length, taper = box(best_x, *best_args)
    return Rect3D(c, u, v, float(w), float(h)), float(length), float(taper)
