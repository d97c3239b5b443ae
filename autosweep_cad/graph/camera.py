"""The camera of a part graph: its pose and its pinhole intrinsics, one type for each.

:class:`Camera` is what a part graph stores (intrinsics plus the rigid pose that maps
camera to world). :class:`Intrinsics` is the pinhole alone, in pixels, for an image of
``width`` x ``height``; the modeling stage, the rasterizer, the renderer and the overlay
all use it. Axes as in OpenCV: x right, y down, z forward; pixel ``(row i, column j)`` is
centred at ``(j + 0.5, i + 0.5)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["Camera", "Intrinsics", "Vec3", "world_to_camera"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in pixels; ``world_from_camera`` : (4, 4) row-major, rigid."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_from_camera: tuple[tuple[float, float, float, float], ...]

    @classmethod
    def look_at(
        cls,
        eye: Vec3,
        target: Vec3,
        *,
        width: int,
        height: int,
        vfov_deg: float,
        up: Vec3 = (0.0, 0.0, 1.0),
    ) -> Camera:
        """A camera at ``eye`` looking at ``target`` with the given vertical field of view."""
        z = np.subtract(target, eye).astype(float)
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("view direction is parallel to 'up'")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)  # image down
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
        f = 0.5 * height / math.tan(math.radians(vfov_deg) / 2)
        return cls(
            width=width,
            height=height,
            fx=f,
            fy=f,
            cx=width / 2,
            cy=height / 2,
            world_from_camera=tuple(tuple(float(v) for v in row) for row in m),  # type: ignore[misc]
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "world_from_camera": [list(r) for r in self.world_from_camera],
        }

    @property
    def intrinsics(self) -> Intrinsics:
        """The pinhole of this camera, without its pose."""
        return Intrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def square(cls, f: float, width: int, height: int, cx: float | None = None, cy: float | None = None) -> Intrinsics:
        """Square pixels of focal ``f``; the principal point defaults to the image centre."""
        return cls(width, height, f, f, width / 2 if cx is None else cx, height / 2 if cy is None else cy)

    @classmethod
    def of(cls, camera: Camera) -> Intrinsics:
        """The intrinsics of a part graph's :class:`Camera`."""
        return camera.intrinsics

    @property
    def f(self) -> float:
        """The focal length of square pixels (the modeling stage fits one)."""
        return self.fx

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera for an image ``factor`` times larger (supersampling)."""
        return Intrinsics(
            round(self.width * factor),
            round(self.height * factor),
            self.fx * factor,
            self.fy * factor,
            self.cx * factor,
            self.cy * factor,
        )

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def project(self, pts: np.ndarray) -> np.ndarray:
        """(n, 3) camera frame -> (n, 2) pixels (x right, y down)."""
        pts = np.atleast_2d(pts)
        return np.column_stack([self.fx * pts[:, 0] / pts[:, 2] + self.cx, self.fy * pts[:, 1] / pts[:, 2] + self.cy])

    def ray(self, px: np.ndarray) -> np.ndarray:
        """(n, 2) pixels -> (n, 3) ray directions with z = 1."""
        px = np.atleast_2d(px)
        return np.column_stack([(px[:, 0] - self.cx) / self.fx, (px[:, 1] - self.cy) / self.fy, np.ones(len(px))])


def world_to_camera(points: npt.ArrayLike, world_from_camera: npt.ArrayLike) -> np.ndarray:
    """``points`` : (n, 3) world -> (n, 3) camera frame, given the 4x4 camera pose."""
    m = np.asarray(world_from_camera, dtype=float)
    r, t = m[:3, :3], m[:3, 3]
    return (np.asarray(points, dtype=float) - t) @ r
