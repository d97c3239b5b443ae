"""The designer's operations on a part graph (scale, taper, bend, move, swap, ...) and
their CLI spelling ``--op NAME:PART[:ARGS]`` (:func:`apply_op`, :func:`edit_graph`)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from autosweep_cad.edit.attach import Frames, reshape
from autosweep_cad.edit.paths import parse_set, set_value
from autosweep_cad.edit.tree import children, find_part, finish, replace_parts, subtree
from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
)
from autosweep_cad.graph.transform import placed, transformed, with_points

__all__ = [
    "OPERATIONS",
    "add",
    "apply_op",
    "arc_length",
    "bend",
    "delete",
    "duplicate",
    "edit_graph",
    "move",
    "parse_set",
    "place",
    "rotate",
    "scale",
    "set_height",
    "set_length",
    "set_profile",
    "set_value",
    "straighten",
    "swap_profile",
    "taper",
]

#: Points an arc made by :func:`bend` is interpolated through.
BEND_POINTS = 17


# --------------------------------------------------------------------------- values
# The operations take numbers or their text (the CLI spelling passes text): these
# validators parse and check both.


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


# --------------------------------------------------------------------------- high level


def scale(graph: PartGraph, name: str, factor: float | str, *, along_axis: bool = False) -> PartGraph:
    """Scale a part about its first trajectory point.

    Uniform (the default): trajectory and profile, and the whole subtree with it.
    ``along_axis``: the trajectory only (a longer or shorter part, same profile); the
    children are re-attached.
    """
    where = f"scale {name}"
    k = _positive(factor, where, "the factor must be a number > 0")
    part = find_part(graph, name, where)
    origin = np.asarray(part.trajectory.points[0])
    a = k * np.eye(3)
    t = origin - a @ origin
    if along_axis:
        return reshape(graph, name, transformed(part, a, t), where)
    sub = subtree(graph, name)
    new = {n: transformed(graph.part(n), a, t, profile_factor=k) for n in sub}
    return finish(replace_parts(graph, new), sub, where)


def arc_length(part: Part) -> float:
    return Frames(part).length


def set_length(graph: PartGraph, name: str, mm: float | str) -> PartGraph:
    """Make the part's axis ``mm`` long (arc length), scaling it about its first point."""
    where = f"length {name}"
    target = _positive(mm, where, "the length must be a number of mm > 0")
    part = find_part(graph, name, where)
    return scale(graph, name, target / arc_length(part), along_axis=True)


def _z_extent(part: Part) -> tuple[float, float]:
    from autosweep_cad.graph.tube import mesh_part

    z = mesh_part(part).vertices[:, 2]
    return float(z.min()), float(z.max())


def set_height(graph: PartGraph, name: str, mm: float | str) -> PartGraph:
    """Make the part ``mm`` tall (its solid's extent along world Z), stretching its axis
    along Z about its lowest point; the profile keeps its size."""
    where = f"height {name}"
    target = _positive(mm, where, "the height must be a number of mm > 0")
    part = find_part(graph, name, where)
    pts = np.asarray(part.trajectory.points)
    if np.ptp(pts[:, 2]) < 1e-9:
        raise BadInputError(
            where, "the axis is horizontal, so stretching it along Z does nothing: set the profile size instead"
        )
    z0, z1 = _z_extent(part)
    if target <= (z1 - z0) - np.ptp(pts[:, 2]):
        raise BadInputError(
            where, f"{target:g} mm is less than the profile alone takes up ({(z1 - z0) - np.ptp(pts[:, 2]):.3g} mm)"
        )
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
        new = transformed(new, a, np.array([0.0, 0.0, lo - k * lo]))
    return reshape(graph, name, new, where)


def set_profile(
    graph: PartGraph,
    name: str,
    *,
    radius: float | None = None,
    width: float | None = None,
    height: float | None = None,
    angle_deg: float | None = None,
) -> PartGraph:
    """Set the profile's size (at scale 1): ``radius`` of a circle, ``width``/``height``/
    ``angle_deg`` of a rectangle. The children are re-attached."""
    where = f"size {name}"
    part = find_part(graph, name, where)
    prof = part.profile
    if isinstance(prof, Circle):
        if width is not None or height is not None or angle_deg is not None:
            raise BadInputError(where, "a circle profile has only a radius (swap it to a rectangle first)")
        if radius is None:
            raise BadInputError(where, "give radius=MM")
        new_prof: Circle | Rectangle = Circle(_positive(radius, where, "radius must be a number of mm > 0"))
    else:
        if radius is not None:
            raise BadInputError(
                where, "a rectangle profile has width, height and angle_deg, not a radius (swap it to a circle first)"
            )
        if width is None and height is None and angle_deg is None:
            raise BadInputError(where, "give width=MM, height=MM or angle_deg=DEG")
        new_prof = Rectangle(
            prof.width if width is None else _positive(width, where, "width must be a number of mm > 0"),
            prof.height if height is None else _positive(height, where, "height must be a number of mm > 0"),
            prof.angle_deg if angle_deg is None else _number(angle_deg, where),
        )
    return reshape(graph, name, replace(part, profile=new_prof), where)


def taper(
    graph: PartGraph, name: str, ratio: float | str | None = None, *, scales: Sequence[float | str] | None = None
) -> PartGraph:
    """Change the scale law: ``ratio`` makes it linear from the first frame's scale to
    ``ratio`` times it (1 = no taper); ``scales`` replaces it by the given frames."""
    where = f"taper {name}"
    part = find_part(graph, name, where)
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
    return reshape(graph, name, replace(part, scales=law), where)


def bend(graph: PartGraph, name: str, degrees: float | str) -> PartGraph:
    """Bend the axis into a circular arc that turns by ``degrees`` in its plane.

    The arc keeps the first point, the start direction and the arc length; positive
    angles turn towards the in-plane normal (plane normal x tangent). 0 straightens.
    """
    where = f"bend {name}"
    theta = math.radians(_number(degrees, where))
    if abs(theta) > math.radians(350):
        raise BadInputError(where, f"the bend must stay within -350..350 degrees (got {degrees})")
    part = find_part(graph, name, where)
    fr = Frames(part)
    p0, t0, n0, _ = fr.at(0.0)
    length = fr.length
    if abs(theta) < 1e-9:
        pts = np.array([p0, p0 + length * t0])
        return reshape(graph, name, with_points(part, pts, curve=CurveKind.LINE), where)
    r = length / theta
    phi = np.linspace(0.0, theta, BEND_POINTS)
    pts = p0 + np.outer(r * np.sin(phi), t0) + np.outer(r * (1 - np.cos(phi)), n0)
    return reshape(graph, name, with_points(part, pts, curve=CurveKind.SPLINE), where)


def straighten(graph: PartGraph, name: str) -> PartGraph:
    """Make the axis a straight line from its first point along its start direction,
    keeping its arc length (the same as ``bend(..., 0)``)."""
    return bend(graph, name, 0.0)


def move(graph: PartGraph, name: str, offset: Sequence[float] | str) -> PartGraph:
    """Translate a part and its subtree by ``offset`` (x, y, z) mm."""
    where = f"move {name}"
    find_part(graph, name, where)
    t = _vec3(offset, where)
    sub = subtree(graph, name)
    new = {n: transformed(graph.part(n), np.eye(3), t) for n in sub}
    return finish(replace_parts(graph, new), sub, where)


def place(
    graph: PartGraph, rotation: Sequence[Sequence[float]], offset: Sequence[float], *, prefix: str = ""
) -> PartGraph:
    """The whole object moved rigidly, ``p -> rotation p + offset``, its parts renamed
    ``prefix + name`` (to set a second object beside a first in one graph)."""
    where = "place"
    rot = np.asarray(rotation, dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise BadInputError(where, "rotation must be a 3x3 proper rotation matrix")
    return placed(graph, rot, _vec3(offset, where), prefix=prefix)


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def rotate(
    graph: PartGraph, name: str, axis: str | Sequence[float], degrees: float, *, about: Sequence[float] | None = None
) -> PartGraph:
    """Rotate a part and its subtree by ``degrees`` about ``axis`` (``x``, ``y``, ``z`` or
    a vector) through ``about`` (default: the part's first trajectory point)."""
    where = f"rotate {name}"
    part = find_part(graph, name, where)
    ax = np.array(_AXES[axis.lower()]) if isinstance(axis, str) and axis.lower() in _AXES else _vec3(axis, where)
    if np.linalg.norm(ax) < 1e-12:
        raise BadInputError(where, "the rotation axis must not be the zero vector")
    ax = ax / np.linalg.norm(ax)
    a = math.radians(_number(degrees, where))
    k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    rot = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k
    pivot = np.asarray(part.trajectory.points[0]) if about is None else _vec3(about, where)
    t = pivot - rot @ pivot
    sub = subtree(graph, name)
    new = {n: transformed(graph.part(n), rot, t) for n in sub}
    return finish(replace_parts(graph, new), sub, where)


def swap_profile(
    graph: PartGraph, name: str, *, radius: float | None = None, width: float | None = None, height: float | None = None
) -> PartGraph:
    """Swap a circle for a rectangle (a cylinder becomes a cuboid) or back.

    By default a circle of radius r becomes a 2r x 2r square (the same outer size) and
    a w x h rectangle a circle of radius (w + h) / 4; the sizes can be given instead.
    """
    where = f"swap {name}"
    part = find_part(graph, name, where)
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
        r = (
            (prof.width + prof.height) / 4
            if radius is None
            else _positive(radius, where, "radius must be a number of mm > 0")
        )
        new = replace(part, kind=PartKind.CYLINDER, profile=Circle(r))
    return reshape(graph, name, new, where)


def duplicate(graph: PartGraph, name: str, new_name: str, *, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> PartGraph:
    """Copy one part (not its children) under ``new_name``, moved by ``offset`` mm, with
    the same parent."""
    where = f"duplicate {name}"
    part = find_part(graph, name, where)
    if new_name in graph.names:
        raise BadInputError(where, f"a part named '{new_name}' already exists")
    copy = transformed(replace(part, name=new_name), np.eye(3), _vec3(offset, where))
    index = graph.names.index(name)
    parts = graph.parts[: index + 1] + (copy,) + graph.parts[index + 1 :]
    return finish(replace(graph, parts=parts), [new_name], where)


def delete(graph: PartGraph, name: str) -> PartGraph:
    """Remove a part that has no children (delete the children first)."""
    where = f"delete {name}"
    find_part(graph, name, where)
    kids = [c.name for c in children(graph, name)]
    if kids:
        raise BadInputError(where, f"'{name}' has children ({', '.join(kids)}): delete or re-parent them first")
    if len(graph.parts) == 1:
        raise BadInputError(where, "cannot delete the only part")
    return finish(graph.keeping(n for n in graph.names if n != name), (), where)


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
    return finish(edited, [edited.parts[-1].name], f"add {edited.parts[-1].name}")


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
    handler = OPERATIONS[op]
    assert handler is not None  # only "add" has none, and it returned above
    return handler(graph, bits[0], bits[1:], where)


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
