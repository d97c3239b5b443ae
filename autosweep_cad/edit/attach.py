"""Re-attaching children: a child's ends that touch its parent keep their place in the
parent's sweep coordinates when the parent changes shape (see :mod:`autosweep_cad.edit`)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from autosweep_cad.edit.tree import finish, replace_parts, subtree
from autosweep_cad.errors import PartGraphError
from autosweep_cad.graph import (
    Circle,
    Part,
    PartGraph,
)
from autosweep_cad.graph.transform import rotation_between, with_points

#: A child end counts as touching its parent within this fraction of the parent's size.
ATTACH_REL = 0.02


class Frames:
    """A part's axis, sampled: centres, tangents, scale law and profile extent by arc length."""

    def __init__(self, part: Part) -> None:
        from autosweep_cad.graph.axis import sweep_path

        sp = sweep_path(part)
        s = sp.samples
        self.part = part
        self.points, self.tangents = s.points, s.tangents
        self.length = float(s.arclength[-1])
        self.frac = s.arclength / self.length
        self.scale = sp.scale
        self.binormal = np.asarray(part.trajectory.plane.normal, dtype=float)

    def at(self, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Centre, tangent, in-plane normal and scale at arc-length fraction ``f``."""
        f = float(np.clip(f, 0.0, 1.0))
        c = np.array([np.interp(f, self.frac, self.points[:, k]) for k in range(3)])
        t = np.array([np.interp(f, self.frac, self.tangents[:, k]) for k in range(3)])
        t /= np.linalg.norm(t)
        n = np.cross(self.binormal, t)
        n /= np.linalg.norm(n)
        return c, t, n, float(np.interp(f, self.frac, self.scale))

    def boundary(self, phi: float, scale: float) -> float:
        """Distance from the axis to the profile's outline in local direction ``phi``."""
        prof = self.part.profile
        if isinstance(prof, Circle):
            return prof.radius * scale
        a = phi - math.radians(prof.angle_deg)
        c, s = abs(math.cos(a)), abs(math.sin(a))
        hw, hh = 0.5 * prof.width * scale, 0.5 * prof.height * scale
        return min(hw / c if c > 1e-12 else math.inf, hh / s if s > 1e-12 else math.inf)

    def locate(self, q: np.ndarray) -> tuple[float, float, float, float, float]:
        """``(fraction, along, rho, phi, gap)`` of point ``q`` in sweep coordinates.

        ``along`` is the distance beyond an end cap (0 between the caps), ``rho`` and
        ``phi`` the polar position around the axis, ``gap`` the distance outside the solid.
        """
        d = np.linalg.norm(self.points - q, axis=1)
        i = int(np.argmin(d))
        best = (float(self.frac[i]), self.points[i])
        for j in (i - 1, i):  # refine on the neighbouring segments
            if 0 <= j < len(self.points) - 1:
                a, b = self.points[j], self.points[j + 1]
                seg = b - a
                u = float(np.clip(np.dot(q - a, seg) / max(np.dot(seg, seg), 1e-300), 0.0, 1.0))
                p = a + u * seg
                if np.linalg.norm(q - p) <= np.linalg.norm(q - best[1]):
                    best = (float(self.frac[j] + u * (self.frac[j + 1] - self.frac[j])), p)
        f = best[0]
        c, t, n, s = self.at(f)
        rel = q - c
        along = float(np.dot(rel, t)) if f <= 0.0 or f >= 1.0 else 0.0
        rel = rel - along * t
        u, v = float(np.dot(rel, n)), float(np.dot(rel, self.binormal))
        rho, phi = math.hypot(u, v), math.atan2(v, u)
        outside = max(rho - self.boundary(phi, s), 0.0)
        return f, along, rho, phi, math.hypot(outside, along)

    def place(self, f: float, along: float, rho: float, phi: float, old: Frames) -> np.ndarray:
        """The point with ``old``'s sweep coordinates, on this (edited) axis.

        Outside the solid a point keeps its gap to the surface. Inside, it keeps its depth
        below the nearest surface (the side, or an end cap), so a handle's end stays as
        deep in the wall and a stem as far into its base; along the other directions it
        keeps its fraction (of the radius, of the length).
        """
        _, _, _, s_old = old.at(f)
        r_old = old.boundary(phi, s_old)
        if rho > r_old or along != 0.0:
            c, t, n, s = self.at(f)
            rho_new = rho - r_old + self.boundary(phi, s)
        else:
            depths = (r_old - rho, f * old.length, (1 - f) * old.length)
            nearest = int(np.argmin(depths))
            if nearest == 1 and self.length > 2 * depths[1]:
                f = depths[1] / self.length
            elif nearest == 2 and self.length > 2 * depths[2]:
                f = 1 - depths[2] / self.length
            c, t, n, s = self.at(f)
            r_new = self.boundary(phi, s)
            rho_new = r_new - depths[0] if nearest == 0 and r_new > 2 * depths[0] else rho * r_new / r_old
        return c + along * t + rho_new * (math.cos(phi) * n + math.sin(phi) * self.binormal)

    @property
    def size(self) -> float:
        span = np.ptp(self.points, axis=0)
        return float(np.linalg.norm(span) + 2 * self.part.profile.half_extent_in_plane() * self.scale.max())


def reattach(child: Part, old: Part, new: Part) -> Part:
    """Move ``child`` so that its ends that touch ``old`` touch ``new`` the same way."""
    fo, fn = Frames(old), Frames(new)
    pts = np.asarray(child.trajectory.points, dtype=float)
    ends = [0, len(pts) - 1]
    located = [fo.locate(pts[i]) for i in ends]
    reach = child.profile.half_extent_in_plane() * max(child.scales) + ATTACH_REL * fo.size
    anchors = [k for k, loc in enumerate(located) if loc[4] <= reach]
    if not anchors:
        anchors = [int(np.argmin([loc[4] for loc in located]))]
    moved = {k: fn.place(*located[k][:4], fo) for k in anchors}
    if len(anchors) == 1 or np.linalg.norm(pts[-1] - pts[0]) < 1e-9:
        k = anchors[0]
        return with_points(child, pts + (moved[k] - pts[ends[k]]))
    a0, a1 = pts[0], pts[-1]
    b0, b1 = moved[0], moved[1]
    d0, d1 = a1 - a0, b1 - b0
    if np.linalg.norm(d1) < 1e-9:
        raise PartGraphError(f"{child.name}.trajectory", f"both ends would meet after editing '{old.name}'")
    u0, u1 = d0 / np.linalg.norm(d0), d1 / np.linalg.norm(d1)
    normal = np.asarray(child.trajectory.plane.normal, dtype=float)
    new_normal = rotation_between(u0, u1) @ normal
    w0, w1 = np.cross(normal, u0), np.cross(new_normal, u1)
    rel = pts - a0
    along = rel @ u0 / np.linalg.norm(d0)
    side, off = rel @ w0, rel @ normal
    out = b0 + np.outer(along, d1) + np.outer(side, w1) + np.outer(off, new_normal)
    return with_points(child, out, normal=new_normal)


def propagate(graph: PartGraph, old_graph: PartGraph, names: Iterable[str]) -> PartGraph:
    """Re-attach the children of every part in ``names`` that changed shape, recursively."""
    todo = [n for n in names if n in graph.names]
    parts = {p.name: p for p in graph.parts}
    old_parts = {p.name: p for p in old_graph.parts}
    while todo:
        name = todo.pop(0)
        old, new = old_parts.get(name), parts[name]
        if old is None or old == new:
            continue
        for child in [p for p in parts.values() if p.parent == name]:
            if child.name not in old_parts or child != old_parts[child.name]:
                continue  # already moved by the edit itself
            parts[child.name] = reattach(child, old, new)
            todo.append(child.name)
    return replace(graph, parts=tuple(parts[p.name] for p in graph.parts))


def reshape(graph: PartGraph, name: str, new_part: Part, where: str) -> PartGraph:
    """Replace one part's shape and re-attach its subtree."""
    edited = replace_parts(graph, {name: new_part})
    edited = propagate(edited, graph, [name])
    return finish(edited, subtree(edited, new_part.name), where)
