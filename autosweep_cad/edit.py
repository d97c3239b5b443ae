"""Scripted edits of a part graph: change parts by name, then rebuild and export.

Every function takes a :class:`PartGraph` and returns a new, validated one (graphs are
frozen). Two levels:

* **Low level**, :func:`set_value`: a dotted path into the graph's JSON form and a typed
  value, ``set_value(g, "body_0.profile.radius", 30)``. The value must have the type of
  the field it replaces; the whole graph is then re-validated.
* **High level**, the operations a designer asks for: :func:`scale` (uniform or along
  the axis only), :func:`set_length`, :func:`set_height`, :func:`set_profile`,
  :func:`taper`, :func:`bend`, :func:`straighten`, :func:`move`, :func:`rotate`,
  :func:`swap_profile`, :func:`duplicate`, :func:`delete` and :func:`add`.

Parts stay attached to their parents. Rigid edits (move, rotate, uniform scale) carry
a part's whole subtree along. An edit that changes a part's shape re-attaches each child:
the child's trajectory ends that touch the parent (its *anchors*) are expressed in the
parent's sweep coordinates (arc-length fraction, angle around the axis, and the gap to
the surface, or for a point inside the depth below the nearest side or end cap) and
mapped onto the edited parent. One anchor moves the child rigidly; two anchors (a handle) stretch it
along the line between them and keep its reach. Grandchildren follow in turn.

Every edit is checked: a bad path, a value of the wrong type, an unknown part or an
edit that makes a sweep self-intersect raises :class:`BadInputError` (or its subclass
:class:`PartGraphError`) with a one-line message, before anything is written.

The CLI spellings (``--set PATH=VALUE`` and ``--op NAME:PART[:ARGS]``) are parsed by
:func:`parse_set` and :func:`apply_op`; :func:`edit_graph` applies a list of both.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import BadInputError, PartGraphError
from .graph import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)

__all__ = [
    "set_value",
    "parse_set",
    "scale",
    "set_length",
    "set_height",
    "set_profile",
    "taper",
    "bend",
    "straighten",
    "move",
    "rotate",
    "place",
    "swap_profile",
    "duplicate",
    "delete",
    "add",
    "apply_op",
    "edit_graph",
    "OPERATIONS",
]

#: Points an arc made by :func:`bend` is interpolated through.
BEND_POINTS = 17
#: A child end counts as touching its parent within this fraction of the parent's size.
ATTACH_REL = 0.02


# --------------------------------------------------------------------------- helpers


def _part(graph: PartGraph, name: str, where: str | None = None) -> Part:
    try:
        return graph.part(name)
    except KeyError:
        raise BadInputError(where or name, f"no part named '{name}' (parts: {', '.join(graph.names)})") from None


def _children(graph: PartGraph, name: str) -> list[Part]:
    return [p for p in graph.parts if p.parent == name]


def _subtree(graph: PartGraph, name: str) -> list[str]:
    """``name`` and every part below it, parents before children."""
    out, todo = [], [name]
    while todo:
        n = todo.pop(0)
        out.append(n)
        todo.extend(c.name for c in _children(graph, n))
    return out


def _replace_parts(graph: PartGraph, new: dict[str, Part]) -> PartGraph:
    return replace(graph, parts=tuple(new.get(p.name, p) for p in graph.parts))


def _finish(graph: PartGraph, changed: Iterable[str], where: str) -> PartGraph:
    """Validate the edited graph and refuse sweeps that would self-intersect."""
    from .build import check_sweep

    graph = graph.validated()
    for name in changed:
        if name in graph.names:
            try:
                check_sweep(graph.part(name))
            except PartGraphError as err:
                raise PartGraphError(err.where, f"{err.what} (after {where})") from err
    return graph


def _positive(value: Any, where: str, what: str = "must be a number > 0") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(where, f"{what} (got {value!r})") from None
    if not (math.isfinite(v) and v > 0):
        raise BadInputError(where, f"{what} (got {value!r})")
    return v


def _number(value: Any, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(where, f"must be a number (got {value!r})") from None
    if not math.isfinite(v):
        raise BadInputError(where, f"must be a finite number (got {value!r})")
    return v


def _vec3(value: Any, where: str) -> np.ndarray:
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    try:
        items = list(value)
    except TypeError:
        raise BadInputError(where, f"must be three numbers x,y,z (got {value!r})") from None
    if len(items) != 3:
        raise BadInputError(where, f"must be three numbers x,y,z (got {len(items)})")
    return np.array([_number(v, where) for v in items])


def _tuple3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _with_points(part: Part, points: np.ndarray, *, normal: np.ndarray | None = None, curve: CurveKind | None = None) -> Part:
    n = np.asarray(part.trajectory.plane.normal) if normal is None else normal / np.linalg.norm(normal)
    traj = Trajectory(
        curve=part.trajectory.curve if curve is None else curve,
        plane=TrajectoryPlane(origin=_tuple3(points[0]), normal=_tuple3(n)),
        points=tuple(_tuple3(p) for p in points),
    )
    return replace(part, trajectory=traj)


def _affine(part: Part, a: np.ndarray, t: np.ndarray, *, profile_factor: float = 1.0) -> Part:
    """``p -> a p + t`` on the trajectory (the plane follows), profile scaled by a factor."""
    pts = np.asarray(part.trajectory.points) @ a.T + t
    normal = np.linalg.solve(a.T, np.asarray(part.trajectory.plane.normal))
    new = _with_points(part, pts, normal=normal)
    if profile_factor != 1.0:
        new = replace(new, profile=_scaled_profile(part.profile, profile_factor))
    return new


def _scaled_profile(profile, k: float):
    if isinstance(profile, Circle):
        return Circle(profile.radius * k)
    return Rectangle(profile.width * k, profile.height * k, profile.angle_deg)


# --------------------------------------------------------------------------- re-attaching children


class _Frames:
    """A part's axis, sampled: centres, tangents, scale law and profile extent by arc length."""

    def __init__(self, part: Part) -> None:
        from .build import sweep_path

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

    def place(self, f: float, along: float, rho: float, phi: float, old: _Frames) -> np.ndarray:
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


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: turn half a circle about any perpendicular axis
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _reattach(child: Part, old: Part, new: Part) -> Part:
    """Move ``child`` so that its ends that touch ``old`` touch ``new`` the same way."""
    fo, fn = _Frames(old), _Frames(new)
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
        return _with_points(child, pts + (moved[k] - pts[ends[k]]))
    a0, a1 = pts[0], pts[-1]
    b0, b1 = moved[0], moved[1]
    d0, d1 = a1 - a0, b1 - b0
    if np.linalg.norm(d1) < 1e-9:
        raise PartGraphError(f"{child.name}.trajectory", f"both ends would meet after editing '{old.name}'")
    u0, u1 = d0 / np.linalg.norm(d0), d1 / np.linalg.norm(d1)
    normal = np.asarray(child.trajectory.plane.normal, dtype=float)
    new_normal = _rotation_between(u0, u1) @ normal
    w0, w1 = np.cross(normal, u0), np.cross(new_normal, u1)
    rel = pts - a0
    along = rel @ u0 / np.linalg.norm(d0)
    side, off = rel @ w0, rel @ normal
    out = b0 + np.outer(along, d1) + np.outer(side, w1) + np.outer(off, new_normal)
    return _with_points(child, out, normal=new_normal)


def _propagate(graph: PartGraph, old_graph: PartGraph, names: Iterable[str]) -> PartGraph:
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
            parts[child.name] = _reattach(child, old, new)
            todo.append(child.name)
    return replace(graph, parts=tuple(parts[p.name] for p in graph.parts))


def _reshape(graph: PartGraph, name: str, new_part: Part, where: str) -> PartGraph:
    """Replace one part's shape and re-attach its subtree."""
    edited = _replace_parts(graph, {name: new_part})
    edited = _propagate(edited, graph, [name])
    return _finish(edited, _subtree(edited, new_part.name), where)


# --------------------------------------------------------------------------- low level


def _tokens(path: str) -> list[str | int]:
    """``body_0.trajectory.points[1][2]`` -> ['body_0', 'trajectory', 'points', 1, 2]."""
    out: list[str | int] = []
    for chunk in path.split("."):
        if not chunk:
            raise BadInputError(path, "empty name in the path")
        head, _, rest = chunk.partition("[")
        if head:
            out.append(head)
        if rest:
            for idx in ("[" + rest).split("[")[1:]:
                if not idx.endswith("]") or not idx[:-1].lstrip("-").isdigit():
                    raise BadInputError(path, f"bad index '[{idx}' (use [0], [1], ...)")
                out.append(int(idx[:-1]))
    return out


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, dict):
        return "an object"
    return "null"


def _coerce(old: Any, value: Any, where: str, raw: str | None) -> Any:
    """Check that ``value`` may replace ``old`` (same JSON type; strings/null interchange)."""
    if isinstance(old, bool) or isinstance(value, bool):
        if isinstance(old, bool) and isinstance(value, bool):
            return value
    elif isinstance(old, (int, float)):
        if isinstance(value, (int, float)):
            if not math.isfinite(float(value)):
                raise PartGraphError(where, f"must be a finite number (got {value})")
            return value
    elif old is None or isinstance(old, str):
        if value is None or isinstance(value, str):
            return value
        if raw is not None and isinstance(old, str):
            return raw  # a name like 123 given bare on the command line
    elif isinstance(old, list):
        if isinstance(value, list):
            return value
    elif isinstance(old, dict):
        if isinstance(value, dict):
            return value
    raise PartGraphError(where, f"must be {_type_name(old)} (got {_describe(value)})")


def _describe(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def set_value(graph: PartGraph, path: str, value: Any, *, raw: str | None = None) -> PartGraph:
    """Set the field at dotted ``path`` (``body_0.profile.radius``) to ``value``.

    The first name is a part (or ``name``/``camera`` of the graph). ``value`` must have
    the JSON type of the value it replaces. Renaming a part renames its children's
    ``parent``. Children of a part whose shape changes are re-attached.
    """
    tokens = _tokens(path)
    doc = graph.to_dict()
    head = tokens[0]
    if isinstance(head, str) and head in graph.names:
        index = graph.names.index(head)
        node: Any = doc["parts"][index]
    elif head in ("name", "camera"):
        node = doc
        index = None
    else:
        raise BadInputError(path, f"no part named '{head}' (parts: {', '.join(graph.names)}; or name, camera)")
    keys = tokens[1:] if index is not None else tokens
    if not keys:
        raise BadInputError(path, "names a whole part: add a field, e.g. " + f"{head}.profile.radius")
    where = str(head)
    for k, key in enumerate(keys):
        last = k == len(keys) - 1
        if isinstance(key, int):
            if not isinstance(node, list):
                raise BadInputError(path, f"{where} is not a list")
            if not -len(node) <= key < len(node):
                raise BadInputError(path, f"no such index ({where} has {len(node)} items)")
            where = f"{where}[{key}]"
        else:
            if not isinstance(node, dict):
                raise BadInputError(path, f"{where} has no fields")
            if key not in node:
                raise BadInputError(path, f"unknown field '{key}' in {where} (fields: {', '.join(node)})")
            where = f"{where}.{key}" if where else key
        if last:
            node[key] = _coerce(node[key], value, path, raw)
        else:
            node = node[key]
    if index is not None and keys == ["name"] and isinstance(value, str):
        for pd in doc["parts"]:
            if pd["parent"] == head:
                pd["parent"] = value
    edited = PartGraph.from_dict(doc)
    if index is None:
        return _finish(edited, (), f"--set {path}")
    new_name = edited.parts[index].name
    base = graph if new_name == head else _rename(graph, str(head), new_name)
    edited = _propagate(edited, base, [new_name])
    return _finish(edited, _subtree(edited, new_name), f"--set {path}")


def _rename(graph: PartGraph, old: str, new: str) -> PartGraph:
    def one(p: Part) -> Part:
        p = replace(p, name=new) if p.name == old else p
        return replace(p, parent=new) if p.parent == old else p

    return replace(graph, parts=tuple(one(p) for p in graph.parts))


def parse_set(text: str) -> tuple[str, Any, str]:
    """``PATH=VALUE`` -> (path, value, raw). VALUE is JSON, or else a bare string."""
    path, sep, raw = text.partition("=")
    path, raw = path.strip(), raw.strip()
    if not sep or not path:
        raise BadInputError(f"--set {text}", "expected PATH=VALUE, e.g. body_0.profile.radius=30")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return path, value, raw


# --------------------------------------------------------------------------- high level


def scale(graph: PartGraph, name: str, factor: float, *, along_axis: bool = False) -> PartGraph:
    """Scale a part about its first trajectory point.

    Uniform (the default): trajectory and profile, and the whole subtree with it.
    ``along_axis``: the trajectory only (a longer or shorter part, same profile); the
    children are re-attached.
    """
    where = f"scale {name}"
    k = _positive(factor, where, "the factor must be a number > 0")
    part = _part(graph, name, where)
    origin = np.asarray(part.trajectory.points[0])
    a = k * np.eye(3)
    t = origin - a @ origin
    if along_axis:
        return _reshape(graph, name, _affine(part, a, t), where)
    sub = _subtree(graph, name)
    new = {n: _affine(graph.part(n), a, t, profile_factor=k) for n in sub}
    return _finish(_replace_parts(graph, new), sub, where)


def _arc_length(part: Part) -> float:
    return _Frames(part).length


def set_length(graph: PartGraph, name: str, mm: float) -> PartGraph:
    """Make the part's axis ``mm`` long (arc length), scaling it about its first point."""
    where = f"length {name}"
    target = _positive(mm, where, "the length must be a number of mm > 0")
    part = _part(graph, name, where)
    return scale(graph, name, target / _arc_length(part), along_axis=True)


def _z_extent(part: Part) -> tuple[float, float]:
    from .mesh import mesh_part

    z = mesh_part(part).vertices[:, 2]
    return float(z.min()), float(z.max())


def set_height(graph: PartGraph, name: str, mm: float) -> PartGraph:
    """Make the part ``mm`` tall (its solid's extent along world Z), stretching its axis
    along Z about its lowest point; the profile keeps its size."""
    where = f"height {name}"
    target = _positive(mm, where, "the height must be a number of mm > 0")
    part = _part(graph, name, where)
    pts = np.asarray(part.trajectory.points)
    if np.ptp(pts[:, 2]) < 1e-9:
        raise BadInputError(where, "the axis is horizontal, so stretching it along Z does nothing: set the profile size instead")
    z0, z1 = _z_extent(part)
    if target <= (z1 - z0) - np.ptp(pts[:, 2]):
        raise BadInputError(where, f"{target:g} mm is less than the profile alone takes up ({(z1 - z0) - np.ptp(pts[:, 2]):.3g} mm)")
    new = part
    for _ in range(8):  # the profile's own Z extent changes a little with the axis: iterate
        lo, hi = _z_extent(new)
        if abs((hi - lo) - target) <= 1e-6 * target:
            break
        axis_z = np.ptp(np.asarray(new.trajectory.points)[:, 2])
        k = (axis_z + target - (hi - lo)) / axis_z
        if not k > 0:
            raise BadInputError(where, f"cannot reach {target:g} mm by stretching the axis")
        a = np.diag([1.0, 1.0, k])
        new = _affine(new, a, np.array([0.0, 0.0, lo - k * lo]))
    return _reshape(graph, name, new, where)


def set_profile(graph: PartGraph, name: str, *, radius: float | None = None, width: float | None = None,
                height: float | None = None, angle_deg: float | None = None) -> PartGraph:
    """Set the profile's size (at scale 1): ``radius`` of a circle, ``width``/``height``/
    ``angle_deg`` of a rectangle. The children are re-attached."""
    where = f"size {name}"
    part = _part(graph, name, where)
    prof = part.profile
    if isinstance(prof, Circle):
        if width is not None or height is not None or angle_deg is not None:
            raise BadInputError(where, "a circle profile has only a radius (swap it to a rectangle first)")
        if radius is None:
            raise BadInputError(where, "give radius=MM")
        new_prof: Circle | Rectangle = Circle(_positive(radius, where, "radius must be a number of mm > 0"))
    else:
        if radius is not None:
            raise BadInputError(where, "a rectangle profile has width, height and angle_deg, not a radius (swap it to a circle first)")
        if width is None and height is None and angle_deg is None:
            raise BadInputError(where, "give width=MM, height=MM or angle_deg=DEG")
        new_prof = Rectangle(
            prof.width if width is None else _positive(width, where, "width must be a number of mm > 0"),
            prof.height if height is None else _positive(height, where, "height must be a number of mm > 0"),
            prof.angle_deg if angle_deg is None else _number(angle_deg, where),
        )
    return _reshape(graph, name, replace(part, profile=new_prof), where)


def taper(graph: PartGraph, name: str, ratio: float | None = None, *, scales: Sequence[float] | None = None) -> PartGraph:
    """Change the scale law: ``ratio`` makes it linear from the first frame's scale to
    ``ratio`` times it (1 = no taper); ``scales`` replaces it by the given frames."""
    where = f"taper {name}"
    part = _part(graph, name, where)
    if (ratio is None) == (scales is None):
        raise BadInputError(where, "give either an end/start ratio or a list of scales")
    if scales is not None:
        law = tuple(_positive(s, where, "every scale must be a number > 0") for s in scales)
        if len(law) < 2:
            raise BadInputError(where, f"a scale law needs at least 2 frames (got {len(law)})")
    else:
        r = _positive(ratio, where, "the taper ratio must be a number > 0")
        m = max(2, len(part.scales))
        law = tuple(float(part.scales[0] * (1 + (r - 1) * i / (m - 1))) for i in range(m))
    return _reshape(graph, name, replace(part, scales=law), where)


def bend(graph: PartGraph, name: str, degrees: float) -> PartGraph:
    """Bend the axis into a circular arc that turns by ``degrees`` in its plane.

    The arc keeps the first point, the start direction and the arc length; positive
    angles turn towards the in-plane normal (plane normal x tangent). 0 straightens.
    """
    where = f"bend {name}"
    theta = math.radians(_number(degrees, where))
    if abs(theta) > math.radians(350):
        raise BadInputError(where, f"the bend must stay within -350..350 degrees (got {degrees})")
    part = _part(graph, name, where)
    fr = _Frames(part)
    p0, t0, n0, _ = fr.at(0.0)
    length = fr.length
    if abs(theta) < 1e-9:
        pts = np.array([p0, p0 + length * t0])
        return _reshape(graph, name, _with_points(part, pts, curve=CurveKind.LINE), where)
    r = length / theta
    phi = np.linspace(0.0, theta, BEND_POINTS)
    pts = p0 + np.outer(r * np.sin(phi), t0) + np.outer(r * (1 - np.cos(phi)), n0)
    return _reshape(graph, name, _with_points(part, pts, curve=CurveKind.SPLINE), where)


def straighten(graph: PartGraph, name: str) -> PartGraph:
    """Make the axis a straight line from its first point along its start direction,
    keeping its arc length (the same as ``bend(..., 0)``)."""
    return bend(graph, name, 0.0)


def move(graph: PartGraph, name: str, offset: Sequence[float]) -> PartGraph:
    """Translate a part and its subtree by ``offset`` (x, y, z) mm."""
    where = f"move {name}"
    _part(graph, name, where)
    t = _vec3(offset, where)
    sub = _subtree(graph, name)
    new = {n: _affine(graph.part(n), np.eye(3), t) for n in sub}
    return _finish(_replace_parts(graph, new), sub, where)


def place(graph: PartGraph, rotation: Sequence[Sequence[float]], offset: Sequence[float], *, prefix: str = "") -> PartGraph:
    """The whole object moved rigidly, ``p -> rotation p + offset``, its parts renamed
    ``prefix + name`` (to set a second object beside a first in one graph)."""
    where = "place"
    rot = np.asarray(rotation, dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise BadInputError(where, "rotation must be a 3x3 proper rotation matrix")
    t = _vec3(offset, where)
    parts = []
    for p in graph.parts:
        moved = _affine(p, rot, t)
        parts.append(replace(moved, name=prefix + p.name, parent=None if p.parent is None else prefix + p.parent))
    return replace(graph, parts=tuple(parts)).validated()


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def rotate(graph: PartGraph, name: str, axis: str | Sequence[float], degrees: float, *, about: Sequence[float] | None = None) -> PartGraph:
    """Rotate a part and its subtree by ``degrees`` about ``axis`` (``x``, ``y``, ``z`` or
    a vector) through ``about`` (default: the part's first trajectory point)."""
    where = f"rotate {name}"
    part = _part(graph, name, where)
    ax = np.array(_AXES[axis.lower()]) if isinstance(axis, str) and axis.lower() in _AXES else _vec3(axis, where)
    if np.linalg.norm(ax) < 1e-12:
        raise BadInputError(where, "the rotation axis must not be the zero vector")
    ax = ax / np.linalg.norm(ax)
    a = math.radians(_number(degrees, where))
    k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    rot = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k
    pivot = np.asarray(part.trajectory.points[0]) if about is None else _vec3(about, where)
    t = pivot - rot @ pivot
    sub = _subtree(graph, name)
    new = {n: _affine(graph.part(n), rot, t) for n in sub}
    return _finish(_replace_parts(graph, new), sub, where)


def swap_profile(graph: PartGraph, name: str, *, radius: float | None = None, width: float | None = None,
                 height: float | None = None) -> PartGraph:
    """Swap a circle for a rectangle (a cylinder becomes a cuboid) or back.

    By default a circle of radius r becomes a 2r x 2r square (the same outer size) and
    a w x h rectangle a circle of radius (w + h) / 4; the sizes can be given instead.
    """
    where = f"swap {name}"
    part = _part(graph, name, where)
    prof = part.profile
    if isinstance(prof, Circle):
        if radius is not None:
            raise BadInputError(where, "a circle becomes a rectangle: give width= and height=, not radius=")
        w = 2 * prof.radius if width is None else _positive(width, where, "width must be a number of mm > 0")
        h = 2 * prof.radius if height is None else _positive(height, where, "height must be a number of mm > 0")
        new = replace(part, kind=PartKind.CUBOID, profile=Rectangle(w, h, 0.0))
    else:
        if width is not None or height is not None:
            raise BadInputError(where, "a rectangle becomes a circle: give radius=, not width= or height=")
        r = (prof.width + prof.height) / 4 if radius is None else _positive(radius, where, "radius must be a number of mm > 0")
        new = replace(part, kind=PartKind.CYLINDER, profile=Circle(r))
    return _reshape(graph, name, new, where)


def duplicate(graph: PartGraph, name: str, new_name: str, *, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> PartGraph:
    """Copy one part (not its children) under ``new_name``, moved by ``offset`` mm, with
    the same parent."""
    where = f"duplicate {name}"
    part = _part(graph, name, where)
    if new_name in graph.names:
        raise BadInputError(where, f"a part named '{new_name}' already exists")
    copy = _affine(replace(part, name=new_name), np.eye(3), _vec3(offset, where))
    index = graph.names.index(name)
    parts = graph.parts[: index + 1] + (copy,) + graph.parts[index + 1 :]
    return _finish(replace(graph, parts=parts), [new_name], where)


def delete(graph: PartGraph, name: str) -> PartGraph:
    """Remove a part that has no children (delete the children first)."""
    where = f"delete {name}"
    _part(graph, name, where)
    kids = [c.name for c in _children(graph, name)]
    if kids:
        raise BadInputError(where, f"'{name}' has children ({', '.join(kids)}): delete or re-parent them first")
    if len(graph.parts) == 1:
        raise BadInputError(where, "cannot delete the only part")
    return _finish(replace(graph, parts=tuple(p for p in graph.parts if p.name != name)), (), where)


def add(graph: PartGraph, part: Part | dict[str, Any]) -> PartGraph:
    """Add a part, given as a :class:`Part` or as its JSON object (validated)."""
    doc = graph.to_dict()
    pd = part.to_dict() if isinstance(part, Part) else part
    if not isinstance(pd, dict):
        raise BadInputError("add", f"a part must be a JSON object (got {type(pd).__name__})")
    name = pd.get("name")
    if isinstance(name, str) and name in graph.names:
        raise BadInputError("add", f"a part named '{name}' already exists")
    doc["parts"].append(pd)
    edited = PartGraph.from_dict(doc)
    return _finish(edited, [edited.parts[-1].name], f"add {edited.parts[-1].name}")


# --------------------------------------------------------------------------- the CLI spelling


def _kwargs(text: str, where: str, allowed: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in (t for t in text.split(",") if t.strip()):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in allowed:
            raise BadInputError(where, f"expected {'/'.join(allowed)}=VALUE (got '{item}')")
        out[key] = _number(value, where)
    return out


def _op_scale(g, part, args, where):
    return scale(g, part, _one(args, where, "FACTOR"))


def _op_stretch(g, part, args, where):
    return scale(g, part, _one(args, where, "FACTOR"), along_axis=True)


def _op_length(g, part, args, where):
    return set_length(g, part, _one(args, where, "MM"))


def _op_height(g, part, args, where):
    return set_height(g, part, _one(args, where, "MM"))


def _op_size(g, part, args, where):
    text = _one(args, where, "radius=MM or width=MM,height=MM")
    return set_profile(g, part, **_kwargs(text, where, ("radius", "width", "height", "angle_deg")))


def _op_taper(g, part, args, where):
    values = [v for v in _one(args, where, "RATIO or S0,S1,...").split(",") if v.strip()]
    if len(values) == 1:
        return taper(g, part, values[0])
    return taper(g, part, scales=values)


def _op_bend(g, part, args, where):
    return bend(g, part, _one(args, where, "DEGREES"))


def _op_straighten(g, part, args, where):
    _none(args, where)
    return straighten(g, part)


def _op_move(g, part, args, where):
    return move(g, part, _one(args, where, "DX,DY,DZ"))


def _op_rotate(g, part, args, where):
    if len(args) not in (2, 3):
        raise BadInputError(where, "expected rotate:PART:AXIS:DEGREES[:X,Y,Z] (AXIS x, y, z or ax,ay,az)")
    return rotate(g, part, args[0], args[1], about=args[2] if len(args) == 3 else None)


def _op_swap(g, part, args, where):
    sizes = _kwargs(args[0], where, ("radius", "width", "height")) if args else {}
    if len(args) > 1:
        raise BadInputError(where, "expected swap:PART[:radius=MM | :width=MM,height=MM]")
    return swap_profile(g, part, **sizes)


def _op_duplicate(g, part, args, where):
    if not 1 <= len(args) <= 2:
        raise BadInputError(where, "expected duplicate:PART:NEW_NAME[:DX,DY,DZ]")
    return duplicate(g, part, args[0], offset=args[1] if len(args) == 2 else (0, 0, 0))


def _op_delete(g, part, args, where):
    _none(args, where)
    return delete(g, part)


def _one(args: list[str], where: str, what: str) -> str:
    if len(args) != 1 or not args[0].strip():
        raise BadInputError(where, f"expected one argument {what}")
    return args[0]


def _none(args: list[str], where: str) -> None:
    if args:
        raise BadInputError(where, "takes no arguments")


#: ``--op`` names -> their handlers (the spellings are listed in ``autosweep edit --help``).
OPERATIONS = {
    "scale": _op_scale,
    "stretch": _op_stretch,
    "length": _op_length,
    "height": _op_height,
    "size": _op_size,
    "taper": _op_taper,
    "bend": _op_bend,
    "straighten": _op_straighten,
    "move": _op_move,
    "rotate": _op_rotate,
    "swap": _op_swap,
    "duplicate": _op_duplicate,
    "delete": _op_delete,
    "add": None,  # takes a part, not a part name: see apply_op
}


def apply_op(graph: PartGraph, text: str) -> PartGraph:
    """Apply one ``--op`` (``NAME:PART[:ARGS]``; the names are :data:`OPERATIONS`)."""
    where = f"--op {text}"
    op, _, rest = text.partition(":")
    op = op.strip().lower()
    if op not in OPERATIONS:
        raise BadInputError(where, f"unknown operation '{op}' (choose from {', '.join(OPERATIONS)})")
    if op == "add":
        return add(graph, _part_doc(rest, where))
    bits = rest.split(":")
    if not bits[0]:
        raise BadInputError(where, f"expected {op}:PART[:ARGS]")
    return OPERATIONS[op](graph, bits[0], bits[1:], where)


def _part_doc(text: str, where: str) -> Any:
    text = text.strip()
    if not text:
        raise BadInputError(where, "expected add:PART.json or add:{...}")
    if not text.startswith("{"):
        path = Path(text)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise BadInputError(where, f"cannot read {path} ({err.strerror or err})") from err
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise BadInputError(where, f"not valid JSON ({err.msg}, column {err.colno})") from err


def edit_graph(graph: PartGraph, edits: Sequence[tuple[str, str]]) -> PartGraph:
    """Apply edits in order: ``("set", "PATH=VALUE")`` or ``("op", "NAME:PART[:ARGS]")``."""
    for kind, text in edits:
        if kind == "set":
            path, value, raw = parse_set(text)
            graph = set_value(graph, path, value, raw=raw)
        elif kind == "op":
            graph = apply_op(graph, text)
        else:
            raise BadInputError(str(kind), "an edit is ('set', 'PATH=VALUE') or ('op', 'NAME:PART[:ARGS]')")
    return graph
