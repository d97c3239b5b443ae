"""Rigid and affine moves of parts and graphs: the geometry every side moves parts with.

The editor's operations, the synthetic engine (a second object set beside the first)
and the modeling stage (a fitted section resized) share these, so a moved part's plane,
points and profile change in one way everywhere.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from autosweep_cad.graph.model import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    Profile,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)

__all__ = ["placed", "rotation_between", "scaled_profile", "transformed", "tuple3", "with_points"]


def tuple3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def with_points(
    part: Part, points: np.ndarray, *, normal: np.ndarray | None = None, curve: CurveKind | None = None
) -> Part:
    n = np.asarray(part.trajectory.plane.normal) if normal is None else normal / np.linalg.norm(normal)
    traj = Trajectory(
        curve=part.trajectory.curve if curve is None else curve,
        plane=TrajectoryPlane(origin=tuple3(points[0]), normal=tuple3(n)),
        points=tuple(tuple3(p) for p in points),
    )
    return replace(part, trajectory=traj)


def transformed(part: Part, a: np.ndarray, t: np.ndarray, *, profile_factor: float = 1.0) -> Part:
    """``p -> a p + t`` on the trajectory (the plane follows), profile scaled by a factor."""
    pts = np.asarray(part.trajectory.points) @ a.T + t
    normal = np.linalg.solve(a.T, np.asarray(part.trajectory.plane.normal))
    new = with_points(part, pts, normal=normal)
    if profile_factor != 1.0:
        new = replace(new, profile=scaled_profile(part.profile, profile_factor))
    return new


def scaled_profile(profile: Profile, k: float) -> Profile:
    """The profile ``k`` times larger (a rectangle keeps its angle)."""
    if isinstance(profile, Circle):
        return Circle(profile.radius * k)
    return Rectangle(profile.width * k, profile.height * k, profile.angle_deg)


def placed(graph: PartGraph, rotation: np.ndarray, offset: np.ndarray, *, prefix: str = "") -> PartGraph:
    """The whole object moved rigidly, ``p -> rotation p + offset`` (a proper rotation,
    unchecked), its parts renamed ``prefix + name``; validated."""
    parts = []
    for p in graph.parts:
        moved = transformed(p, rotation, offset)
        parts.append(replace(moved, name=prefix + p.name, parent=None if p.parent is None else prefix + p.parent))
    relations = tuple(replace(r, parts=tuple(prefix + n for n in r.parts)) for r in graph.relations)
    return replace(graph, parts=tuple(parts), relations=relations).validated()


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: turn half a circle about any perpendicular axis
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)
