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
* **Box**: when the rectangle caps a straight cuboid body,
  :func:`recognition.modeling.box_fit.fit_box` fits the rectangle, the box's length and
  its taper together to the outlines of the face and the whole body (a small or edge-on
  face's vanishing points are noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import Intrinsics

__all__ = [
    "REFERENCE_DEPTH",
    "Circle3D",
    "Ellipse",
    "Intrinsics",
    "Rect3D",
    "circle_candidates",
    "circle_conic",
    "conic_distance",
    "crack_points",
    "fit_ellipse",
    "fit_quad",
    "focal_from_quad",
    "mask_outline",
    "rect_corners",
    "rectangle_along",
    "rectangle_from_quad",
]

REFERENCE_DEPTH = 1000.0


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

    @classmethod
    def square_across(cls, centre: np.ndarray, tangent: np.ndarray, plane_n: np.ndarray, side: float) -> Rect3D:
        """A square section of a bar at ``centre``, across its unit ``tangent`` there, one
        side along the bar's plane normal ``plane_n`` (a bent bar's sections stay square
        to the plane it bends in)."""
        v = plane_n - (plane_n @ tangent) * tangent
        v = v / np.linalg.norm(v)
        return cls(centre, np.cross(v, -tangent), v, side, side)


def mask_outline(mask: np.ndarray) -> np.ndarray:
    """Boundary points (n, 2) as (x, y) pixel coordinates of the mask's outer contour."""
    import cv2

    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=len)[:, 0, :].astype(float)
    return c + 0.5  # pixel centres


def crack_points(mask: np.ndarray) -> np.ndarray:
    """The mask's boundary (n, 2) as the midpoints of the cracks between inside and
    outside pixels, in the pixel coordinates where pixel ``(x, y)`` spans ``[x, x + 1)``:
    where a filled polygon's edge lies, half a pixel out from the boundary pixels'
    centres (which :func:`mask_outline` gives). Every boundary, holes' too."""
    mp = np.pad(mask, 1)
    yh, xh = np.nonzero(mp[:, 1:] != mp[:, :-1])  # the crack left of column xh - 1
    yv, xv = np.nonzero(mp[1:, :] != mp[:-1, :])  # the crack above row yv - 1
    return np.vstack([np.column_stack([xh, yh - 0.5]), np.column_stack([xv - 0.5, yv])]).astype(float)


def circle_conic(k: Intrinsics, centre: np.ndarray, normal: np.ndarray, radius: float) -> np.ndarray:
    """The image conic (3, 3) of a 3D circle: the ray through pixel ``x`` meets the
    circle's plane at ``X = x (n.c) / (n.x)``, and ``|X - c| = r`` is a quadratic form in
    the ray, ``x^T [s^2 I - s (n c^T + c n^T) + (c.c - r^2) n n^T] x = 0`` with ``s = n.c``."""
    s = float(normal @ centre)
    q = s * s * np.eye(3) - s * (np.outer(normal, centre) + np.outer(centre, normal))
    q += (float(centre @ centre) - radius * radius) * np.outer(normal, normal)
    k_inv = np.array([[1 / k.fx, 0.0, -k.cx / k.fx], [0.0, 1 / k.fy, -k.cy / k.fy], [0.0, 0.0, 1.0]])
    return k_inv.T @ q @ k_inv


def conic_distance(conic: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Signed first-order (Sampson) distance in pixels of image points (n, 2) from a conic:
    its value over its gradient's length, exact on the curve and within a small fraction
    of a pixel near it."""
    x = np.column_stack([pts, np.ones(len(pts))])
    cx = x @ conic
    return np.einsum("ij,ij->i", cx, x) / np.maximum(2.0 * np.linalg.norm(cx[:, :2], axis=1), 1e-12)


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
    u, v = _square_up(*dirs)  # the vanishing points are noisy
    n = np.cross(u, v)
    rays = k.ray(quad)
    centre_ray = k.ray(quad.mean(axis=0)[None])[0]
    c = centre_ray * depth
    hits = rays * ((n @ c) / (rays @ n))[:, None]
    centre = hits.mean(axis=0)
    width = 0.5 * (np.linalg.norm(hits[1] - hits[0]) + np.linalg.norm(hits[2] - hits[3]))
    height = 0.5 * (np.linalg.norm(hits[2] - hits[1]) + np.linalg.norm(hits[3] - hits[0]))
    return _facing(centre, u, v, float(width), float(height))


def _square_up(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit directions of a rectangle's sides, estimated with noise, made square by
    turning each by the same angle about their bisector."""
    bis, dif = u + v, u - v
    bis /= np.linalg.norm(bis)
    dif /= np.linalg.norm(dif)
    return (bis + dif) / math.sqrt(2), (bis - dif) / math.sqrt(2)


def _facing(centre: np.ndarray, u: np.ndarray, v: np.ndarray, width: float, height: float) -> Rect3D:
    """The rectangle with its sides swapped where needed so that u x v faces the camera."""
    if np.cross(u, v) @ centre > 0:
        u, v, width, height = v, u, height, width
    return Rect3D(centre, u, v, width, height)


#: The normals tried by :func:`rectangle_along`: tilts from facing the camera (degrees,
#: a grazing face excluded) by azimuths about the centre ray.
ALONG_TILTS_DEG = np.arange(0.0, 88.0, 1.0)
ALONG_AZIMUTHS_DEG = np.arange(0.0, 360.0, 2.0)


def rectangle_along(
    quad: np.ndarray, k: Intrinsics, into2: np.ndarray, depth: float = REFERENCE_DEPTH
) -> Rect3D | None:
    """The 3D rectangle (centre at ``depth``) whose image is the quadrilateral's
    parallelogram, with its normal seen along the image direction ``into2`` in which its
    body leaves it; None where no normal explains them.

    A small end face is seen nearly as a parallelogram, an affine image of a rectangle,
    whose vanishing points (:func:`rectangle_from_quad`) are too far off to place: on
    the generated bent bars of ``bench/bench_bent_bars.py`` its normal came out 36-52
    degrees off the truth in the median per set. An
    affine view of a rectangle leaves its normal one degree of freedom (the sides must
    only be square in 3D), and where the body leaves the face its axis, the normal, is
    seen too. So each normal facing the camera is scored by how far the sides lifted
    onto its plane are from square plus how far its image turns from ``into2``, and the
    best one taken (16-32 degrees off there). A face whose sides run along
    and across the axis it is tilted about is seen as a rectangle at any tilt, and
    neither cue tells that tilt; only the vanishing points would, too noisy to help."""
    c2 = quad.mean(axis=0)
    r = k.ray(c2[None])[0]
    r /= np.linalg.norm(r)
    centre = r * depth / r[2]
    x, y, z = centre
    jac = (k.f / z) * np.array([[1.0, 0.0, -x / z], [0.0, 1.0, -y / z]])  # image motion of a 3D step
    e1 = np.cross(r, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(r, e1)
    basis = np.column_stack([e1, e2])
    across = np.linalg.inv(jac @ basis)  # an image step -> the 3D step square to the ray
    p0 = basis @ across @ (0.5 * ((quad[1] - quad[0]) + (quad[2] - quad[3])))
    q0 = basis @ across @ (0.5 * ((quad[2] - quad[1]) + (quad[3] - quad[0])))
    th, ph = np.meshgrid(np.radians(ALONG_TILTS_DEG), np.radians(ALONG_AZIMUTHS_DEG), indexing="ij")
    th, ph = th.ravel()[:, None], ph.ravel()[:, None]
    n = -np.cos(th) * r + np.sin(th) * (np.cos(ph) * e1 + np.sin(ph) * e2)  # facing the camera
    rn = n @ r
    side_p = p0 + (-(n @ p0) / rn)[:, None] * r  # the sides lifted along their rays onto each plane
    side_q = q0 + (-(n @ q0) / rn)[:, None] * r
    lp, lq = np.linalg.norm(side_p, axis=1), np.linalg.norm(side_q, axis=1)
    square = np.sum(side_p * side_q, axis=1) / np.maximum(lp * lq, 1e-300)
    seen = -n @ jac.T  # the image of the axis into the body
    cos_turn = seen @ into2 / np.maximum(np.linalg.norm(seen, axis=1) * np.linalg.norm(into2), 1e-300)
    cost = square**2 + np.where(cos_turn > 0, 1.0 - cos_turn**2, 2.0 - cos_turn**2)
    if not np.isfinite(cost).any():
        return None
    i = int(np.nanargmin(cost))
    u, v = side_p[i] / lp[i], side_q[i] / lq[i]
    if not min(np.linalg.norm(u + v), np.linalg.norm(u - v)) > 1e-9:
        return None  # the quadrilateral's sides run together: no rectangle
    return _facing(centre, *_square_up(u, v), float(lp[i]), float(lq[i]))


# ----------------------------------------------------------------------------- rotations, corners


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation by angle |w| about w."""
    t = float(np.linalg.norm(w))
    if t < 1e-12:
        return np.eye(3)
    x, y, z = w / t
    kx = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx


def _corner_offsets(u: np.ndarray, v: np.ndarray, width: float, height: float) -> np.ndarray:
    """A rectangle's corners (4, 3) about its centre, counter-clockwise about u x v."""
    hu, hv = 0.5 * width * u, 0.5 * height * v
    return np.array([-hu - hv, hu - hv, hu + hv, -hu + hv])


def rect_corners(rect: Rect3D) -> np.ndarray:
    """The four corners (4, 3), counter-clockwise about the normal."""
    return rect.centre + _corner_offsets(rect.u, rect.v, rect.width, rect.height)
