"""The part graph: the contract between the image side and the CAD side.

A part graph lists an object's parts, each a profile (circle or rectangle) swept along
a planar trajectory and scaled frame by frame, plus the camera that saw the object.
On disk it is JSON with ``"schema": "autosweep.partgraph/1"``, described by the JSON
Schema shipped as ``autosweep_cad/graph/schema/partgraph-1.schema.json``; in memory it is the
frozen dataclasses below. ``load_graph(save_graph(g)) == g`` holds exactly.

World frame: Z up, the object standing on the XY plane, millimetres. Camera axes as in
OpenCV (x right, y down, z forward); ``world_from_camera`` maps camera to world.

Validation happens once, here, at the boundary: the schema first, then the rules a
schema cannot state (finite numbers, unique names, existing parents, points in their
plane). Rules that need the evaluated curve (a sweep that would self-intersect) live in
:mod:`autosweep_cad.solids.build`, next to the curve they evaluate.
"""

from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass, field
from enum import Enum
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from autosweep_cad import tolerances as tol
from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph.camera import Camera, Vec3

SCHEMA_ID = "autosweep.partgraph/1"

__all__ = [
    "SCHEMA_ID",
    "Camera",
    "Circle",
    "CurveKind",
    "Part",
    "PartGraph",
    "PartKind",
    "Profile",
    "Rectangle",
    "Relation",
    "RelationKind",
    "Trajectory",
    "TrajectoryPlane",
    "floor_height",
    "graph_schema",
    "load_graph",
    "save_graph",
]


class PartKind(str, Enum):
    """The paper's two primitives: generalized cylinders and generalized cuboids."""

    CYLINDER = "cylinder"
    CUBOID = "cuboid"


class CurveKind(str, Enum):
    """How a trajectory runs through its points."""

    LINE = "line"  #: straight, first point to last
    SPLINE = "spline"  #: interpolating spline through every point


@dataclass(frozen=True)
class Circle:
    """A circular profile of ``radius`` mm (scaled per frame by the part's scales)."""

    radius: float
    shape = "circle"

    def half_extent_in_plane(self) -> float:
        """Half-size of the profile along the trajectory's in-plane normal."""
        return self.radius

    def to_dict(self) -> dict[str, Any]:
        return {"shape": self.shape, "radius": self.radius}


@dataclass(frozen=True)
class Rectangle:
    """A rectangular profile.

    ``width`` runs along the trajectory's in-plane normal and ``height`` along the
    trajectory plane's normal, both turned by ``angle_deg`` about the tangent. The frame
    is fixed to the plane, so the rectangle never twists along a curved path.
    """

    width: float
    height: float
    angle_deg: float = 0.0
    shape = "rectangle"

    def half_extent_in_plane(self) -> float:
        a = math.radians(self.angle_deg)
        return 0.5 * (abs(self.width * math.cos(a)) + abs(self.height * math.sin(a)))

    def to_dict(self) -> dict[str, Any]:
        return {
            "shape": self.shape,
            "width": self.width,
            "height": self.height,
            "angle_deg": self.angle_deg,
        }


Profile = Circle | Rectangle


class RelationKind(str, Enum):
    """How parts of one object are tied together beyond their parent chains."""

    #: The parts' straight axes lie on one line: the first part's (the anchor's). Edits
    #: carry the other members with the anchor and keep them on its axis line.
    COAXIAL = "coaxial"
    #: The parts' straight axes are parallel (a table's legs). Edits keep them so: a
    #: member may move, but not turn or bend on its own.
    PARALLEL = "parallel"
    #: The parts stand on one floor: the lowest point of each one's axis lies at one
    #: height (world Z), the first part's (a table's legs, objects on one shelf). Edits
    #: keep them on it: a member may move across the floor or change shape above it.
    SAME_FLOOR = "same_floor"


@dataclass(frozen=True)
class Relation:
    """A relation between ``parts`` (two or more, by name; the first is the anchor)."""

    kind: RelationKind
    parts: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "parts": list(self.parts)}


def floor_height(part: Part) -> float:
    """Where a same-floor member stands: the lowest world Z of its axis points (a line's
    lower end; a spline's lowest point it passes through)."""
    return min(float(p[2]) for p in part.trajectory.points)


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
_KIND_OF_SHAPE = {"circle": PartKind.CYLINDER, "rectangle": PartKind.CUBOID}


@dataclass(frozen=True)
class TrajectoryPlane:
    """The plane a trajectory lies in; ``normal`` is a unit vector."""

    origin: Vec3
    normal: Vec3


@dataclass(frozen=True)
class Trajectory:
    """The axis a profile is swept along: ``points`` : (n, 3) mm, in ``plane``."""

    curve: CurveKind
    plane: TrajectoryPlane
    points: tuple[Vec3, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "curve": self.curve.value,
            "plane": {"origin": list(self.plane.origin), "normal": list(self.plane.normal)},
            "points": [list(p) for p in self.points],
        }


@dataclass(frozen=True)
class Part:
    """One generalized cylinder or cuboid.

    ``scales`` : (m,) are the profile's scale at m frames spaced uniformly by arc
    length from the trajectory's first point to its last.
    """

    name: str
    kind: PartKind
    profile: Profile
    trajectory: Trajectory
    scales: tuple[float, ...]
    parent: str | None = None
    color: str | None = None
    #: How far recognition trusts this part, 0..1 (set by ``autosweep run``; None for a
    #: part made by hand). Written only when set.
    confidence: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind.value,
            "profile": self.profile.to_dict(),
            "trajectory": self.trajectory.to_dict(),
            "scales": list(self.scales),
            "parent": self.parent,
            "color": self.color,
        }
        if self.confidence is not None:
            out["confidence"] = self.confidence
        return out


@dataclass(frozen=True)
class PartGraph:
    """An object as named parts; see the module docstring for frames and units."""

    parts: tuple[Part, ...]
    camera: Camera | None = None
    name: str = "model"
    units: str = "mm"
    schema: str = field(default=SCHEMA_ID)
    #: How far recognition trusts the whole model, 0..1 (see :class:`Part`).
    confidence: float | None = None
    #: Relations between parts (optional; written only when there are some).
    relations: tuple[Relation, ...] = ()

    def part(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "schema": self.schema,
            "name": self.name,
            "units": self.units,
            "camera": None if self.camera is None else self.camera.to_dict(),
        }
        if self.confidence is not None:
            out["confidence"] = self.confidence
        out["parts"] = [p.to_dict() for p in self.parts]
        if self.relations:
            out["relations"] = [r.to_dict() for r in self.relations]
        return out

    def keeping(self, names: Any) -> PartGraph:
        """The graph with only the parts named in ``names`` (order kept), each relation
        narrowed to its kept members and dropped when fewer than two are left."""
        from dataclasses import replace

        keep = set(names)
        relations = []
        for r in self.relations:
            members = tuple(n for n in r.parts if n in keep)
            if len(members) >= 2:
                relations.append(Relation(r.kind, members))
        return replace(self, parts=tuple(p for p in self.parts if p.name in keep), relations=tuple(relations))

    def to_json(self) -> str:
        return _dumps(self.to_dict()) + "\n"

    @classmethod
    def from_dict(cls, doc: Any) -> PartGraph:
        """Validate a decoded JSON document and build the graph (raises PartGraphError)."""
        _check_finite(doc, [])
        _check_schema(doc)
        graph = _graph_from_valid_dict(doc)
        _check_rules(graph)
        return graph

    @classmethod
    def from_json(cls, text: str, *, source: str = "graph") -> PartGraph:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise BadInputError(source, f"not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})") from err
        except RecursionError as err:
            raise BadInputError(source, f"not a part graph: nested deeper than {_MAX_DEPTH} levels") from err
        except ValueError as err:  # e.g. an integer of more than 4300 digits
            raise BadInputError(source, f"not valid JSON ({str(err).split(';')[0]})") from err
        return cls.from_dict(doc)

    def validated(self) -> PartGraph:
        """Re-run every check (after building or editing a graph in code)."""
        return PartGraph.from_dict(self.to_dict())


def _dumps(node: Any, depth: int = 0) -> str:
    """JSON with one line per field and numeric arrays on one line each.

    Scalars go through json.dumps, which writes floats with repr(): every double
    round-trips exactly.
    """
    pad, inner = "  " * depth, "  " * (depth + 1)
    if isinstance(node, dict):
        if not node:
            return "{}"
        items = [f"{inner}{json.dumps(k)}: {_dumps(v, depth + 1)}" for k, v in node.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(node, list):
        if all(not isinstance(v, (dict, list)) for v in node):
            return "[" + ", ".join(json.dumps(v, allow_nan=False) for v in node) + "]"
        return "[\n" + ",\n".join(inner + _dumps(v, depth + 1) for v in node) + "\n" + pad + "]"
    return json.dumps(node, allow_nan=False)


def load_graph(path: str | Path) -> PartGraph:
    """Read and validate a part graph file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as err:
        raise BadInputError(str(path), "no such file") from err
    except IsADirectoryError as err:
        raise BadInputError(str(path), "is a directory, not a part graph file") from err
    except OSError as err:
        raise BadInputError(str(path), f"cannot read ({err.strerror})") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise BadInputError(str(path), "not UTF-8 text") from err
    return PartGraph.from_json(text, source=str(path))


def save_graph(graph: PartGraph, path: str | Path) -> None:
    """Write ``graph`` as JSON, atomically (a temporary file renamed into place)."""
    from autosweep_cad.staging import write_text_atomic

    write_text_atomic(Path(path), graph.to_json())


@lru_cache(maxsize=1)
def graph_schema() -> dict[str, Any]:
    """The JSON Schema shipped with the package."""
    text = resources.files("autosweep_cad.graph").joinpath("schema/partgraph-1.schema.json").read_text()
    return json.loads(text)


# --------------------------------------------------------------------------- checks


def _where(path: list[Any], doc: Any) -> str:
    """Dotted location of a JSON path, naming parts by their name where it is usable."""
    out: list[str] = []
    node = doc
    for i, key in enumerate(path):
        if i == 1 and path[0] == "parts" and isinstance(key, int):
            name = node[key].get("name") if isinstance(node[key], dict) else None
            out = [name if isinstance(name, str) and _is_identifier(name) else f"parts[{key}]"]
        elif isinstance(key, int):
            if out:
                out[-1] = f"{out[-1]}[{key}]"
            else:
                out.append(f"[{key}]")
        else:
            out.append(str(key) if _is_identifier(str(key)) else json.dumps(str(key)))
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            node = None
    return ".".join(out) if out else "graph"


def _is_identifier(name: str) -> bool:
    return _IDENTIFIER.fullmatch(name) is not None


#: No part graph nests deeper than this (parts[i].trajectory.points[j][k] is 5 levels).
_MAX_DEPTH = 16


def _check_finite(node: Any, path: list[Any], root: Any = None) -> None:
    root = node if root is None else root
    if len(path) > _MAX_DEPTH:
        raise PartGraphError(_where(path[:_MAX_DEPTH], root), f"nested deeper than {_MAX_DEPTH} levels")
    if isinstance(node, float) and not math.isfinite(node):
        raise PartGraphError(_where(path, root), f"must be a finite number (got {node})")
    if isinstance(node, int) and not isinstance(node, bool) and not -sys.float_info.max <= node <= sys.float_info.max:
        raise PartGraphError(
            _where(path, root), f"must be a finite number (got an integer of {len(str(abs(node)))} digits)"
        )
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, path + [k], root)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, path + [i], root)


def _describe(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, (dict, list)) else type(value).__name__
    return text if len(text) <= 40 else text[:37] + "..."


def _schema_message(err: Any) -> str:
    """Turn a jsonschema ValidationError into a short human sentence."""
    v, inst, arg = err.validator, err.instance, err.validator_value
    if v == "required":
        missing = [k for k in arg if isinstance(inst, dict) and k not in inst]
        return f"missing field '{missing[0] if missing else arg[0]}'"
    if v == "additionalProperties":
        allowed = set(err.schema.get("properties", {}))
        extra = sorted(k for k in inst if k not in allowed)
        return f"unknown field '{extra[0]}'" if extra else err.message
    if v == "type":
        return f"must be {'an' if arg == 'integer' or arg == 'object' or arg == 'array' else 'a'} {arg} (got {_describe(inst)})"
    if v == "exclusiveMinimum":
        return f"must be > {arg} (got {_describe(inst)})"
    if v == "minimum":
        return f"must be >= {arg} (got {_describe(inst)})"
    if v == "maximum":
        return f"must be <= {arg} (got {_describe(inst)})"
    if v in ("enum", "const"):
        options = arg if v == "enum" else [arg]
        return f"must be one of {', '.join(map(str, options))} (got {_describe(inst)})"
    if v == "pattern":
        if "A-Za-z_" in arg:
            return f"not a safe name (got {_describe(inst)}): use letters, digits and _, not starting with a digit, at most 64 characters"
        return f"must look like #rrggbb (got {_describe(inst)})"
    if v == "minItems":
        return f"needs at least {arg} items (got {len(inst)})"
    if v == "maxItems":
        return f"allows at most {arg} items (got {len(inst)})"
    if v == "anyOf":
        # null or X: report against X, the informative branch.
        sub = [e for e in err.context if e.validator != "type" or e.validator_value != "null"]
        return _schema_message(sub[0]) if sub else err.message
    return err.message


@lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    return jsonschema.Draft202012Validator(graph_schema())


def _check_schema(doc: Any) -> None:
    if not isinstance(doc, dict):
        raise PartGraphError("graph", f"must be a JSON object (got {type(doc).__name__})")
    validator = _validator()
    errors = sorted(validator.iter_errors(doc), key=lambda e: (list(map(str, e.absolute_path)), e.validator))
    if errors:
        # The deepest error first: it names the most precise field.
        err = max(errors, key=lambda e: len(e.absolute_path))
        if err.validator == "anyOf" and err.context:
            deeper = max(err.context, key=lambda e: len(e.absolute_path))
            if len(deeper.absolute_path) > 0 and deeper.validator != "type":
                err = deeper
        raise PartGraphError(_where(list(err.absolute_path), doc), _schema_message(err))


def _vec(v: list[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _graph_from_valid_dict(doc: dict[str, Any]) -> PartGraph:
    parts = []
    for pd in doc["parts"]:
        prof = pd["profile"]
        if prof["shape"] == "circle":
            profile: Profile = Circle(radius=float(prof["radius"]))
        else:
            profile = Rectangle(
                width=float(prof["width"]),
                height=float(prof["height"]),
                angle_deg=float(prof.get("angle_deg", 0.0)),
            )
        td = pd["trajectory"]
        written = _vec(td["plane"]["normal"])
        # Divide by the largest component first: squaring 1e300 overflows to inf, and
        # the "unit" normal would come out as zero.
        big = max(abs(c) for c in written)
        if big < 1e-12:
            raise PartGraphError(f"{pd['name']}.trajectory.plane.normal", "must not be the zero vector")
        normal = (written[0] / big, written[1] / big, written[2] / big)
        length = math.sqrt(sum(c * c for c in normal))
        normal = (normal[0] / length, normal[1] / length, normal[2] / length)
        if max(abs(a - b) for a, b in zip(normal, written, strict=True)) < 1e-12:
            # Already a unit vector (as every graph this project writes has): kept as
            # written, since normalizing again may move its last bit, and a graph read
            # back should be the graph written.
            normal = written
        traj = Trajectory(
            curve=CurveKind(td["curve"]),
            plane=TrajectoryPlane(origin=_vec(td["plane"]["origin"]), normal=normal),
            points=tuple(_vec(p) for p in td["points"]),
        )
        parts.append(
            Part(
                name=pd["name"],
                kind=PartKind(pd["kind"]),
                profile=profile,
                trajectory=traj,
                scales=tuple(float(s) for s in pd["scales"]),
                parent=pd.get("parent"),
                color=None if pd.get("color") is None else pd["color"].upper(),
                confidence=None if pd.get("confidence") is None else float(pd["confidence"]),
            )
        )
    cam = doc.get("camera")
    camera = None
    if cam is not None:
        camera = Camera(
            width=int(cam["width"]),
            height=int(cam["height"]),
            fx=float(cam["fx"]),
            fy=float(cam["fy"]),
            cx=float(cam["cx"]),
            cy=float(cam["cy"]),
            world_from_camera=tuple(tuple(float(x) for x in row) for row in cam["world_from_camera"]),  # type: ignore[misc]
        )
    conf = doc.get("confidence")
    return PartGraph(
        parts=tuple(parts),
        camera=camera,
        name=doc.get("name", "model"),
        confidence=None if conf is None else float(conf),
        relations=tuple(
            Relation(RelationKind(r["kind"]), tuple(str(n) for n in r["parts"])) for r in doc.get("relations", [])
        ),
    )


def _check_rules(graph: PartGraph) -> None:
    import numpy as np

    names = graph.names
    seen: set[str] = set()
    for p in graph.parts:
        if p.name in seen:
            raise PartGraphError(f"{p.name}.name", f"duplicate part name '{p.name}'")
        seen.add(p.name)
    for p in graph.parts:
        _check_part(p, names, np)
    _check_parent_chains(graph)
    _check_relations(graph)
    if graph.camera is not None:
        _check_camera(graph.camera, np)


def _check_part(p: Part, names: tuple[str, ...], np: Any) -> None:
    """A part's profile matches its kind, its sizes stay in range, its trajectory is
    sound and its parent exists."""
    if _KIND_OF_SHAPE[p.profile.shape] is not p.kind:
        raise PartGraphError(
            f"{p.name}.kind",
            f"a {p.kind.value} needs a {'circle' if p.kind is PartKind.CYLINDER else 'rectangle'} profile (got {p.profile.shape})",
        )
    sizes = (
        {"radius": p.profile.radius}
        if isinstance(p.profile, Circle)
        else {"width": p.profile.width, "height": p.profile.height}
    )
    for key, value in sizes.items():
        for s in (min(p.scales), max(p.scales)):
            if not tol.MIN_SIZE_MM <= value * s <= tol.MAX_SIZE_MM:
                raise PartGraphError(
                    f"{p.name}.profile.{key}",
                    f"{value} x scale {s} = {value * s:g} mm is outside {tol.MIN_SIZE_MM}..{tol.MAX_SIZE_MM:g} mm",
                )
    _check_trajectory(p, np)
    if p.parent is not None:
        if p.parent == p.name:
            raise PartGraphError(f"{p.name}.parent", "a part cannot be its own parent")
        if p.parent not in names:
            raise PartGraphError(f"{p.name}.parent", f"no part named '{p.parent}'")


def _check_parent_chains(graph: PartGraph) -> None:
    """Parent chains must end (no cycles)."""
    parent_of = {p.name: p.parent for p in graph.parts}
    for start in graph.names:
        chain, node = [start], parent_of[start]
        while node is not None:
            if node in chain:
                raise PartGraphError(f"{start}.parent", f"parent cycle {' -> '.join([*chain, node])}")
            chain.append(node)
            node = parent_of[node]


#: The relation kinds whose members must have a straight axis (a line to share or to be
#: parallel to); a same-floor member may be any part.
_STRAIGHT_RELATIONS = (RelationKind.COAXIAL, RelationKind.PARALLEL)


def _check_relations(graph: PartGraph) -> None:
    """Relations name existing parts, each once; coaxial and parallel parts have straight
    axes. Whether the geometry holds is the edits' check
    (:func:`autosweep_cad.graph.relations.check_relations`), not a rule of the file."""
    names = set(graph.names)
    for i, r in enumerate(graph.relations):
        where = f"relations[{i}].parts"
        for n in r.parts:
            if n not in names:
                raise PartGraphError(where, f"no part named '{n}'")
        if len(set(r.parts)) != len(r.parts):
            raise PartGraphError(where, "a part is named twice")
        if r.kind in _STRAIGHT_RELATIONS:
            for n in r.parts:
                if graph.part(n).trajectory.curve is not CurveKind.LINE:
                    what = "no axis line to share" if r.kind is RelationKind.COAXIAL else "no axis to keep parallel"
                    raise PartGraphError(where, f"'{n}' is not straight, so it has {what}")


def _check_camera(camera: Camera, np: Any) -> None:
    m = np.asarray(camera.world_from_camera)
    r = m[:3, :3]
    if not np.allclose(m[3], [0, 0, 0, 1], atol=tol.ROTATION_TOL):
        raise PartGraphError("camera.world_from_camera", "last row must be 0 0 0 1")
    with np.errstate(all="ignore"):  # absurd entries overflow: no warning, just the error
        orthonormal = np.allclose(r @ r.T, np.eye(3), atol=tol.ROTATION_TOL) and np.linalg.det(r) > 0
    if not orthonormal:
        raise PartGraphError("camera.world_from_camera", "upper 3x3 must be a rotation (orthonormal, det +1)")


def _check_trajectory(p: Part, np: Any) -> None:
    t = p.trajectory
    pts = np.asarray(t.points, dtype=float)
    where = f"{p.name}.trajectory"
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    if size <= 0:
        raise PartGraphError(f"{where}.points", "all points coincide: the trajectory has no length")
    if size < tol.MIN_SIZE_MM:  # the kernel cannot make an edge this short
        raise PartGraphError(f"{where}.points", f"span {size:.3g} mm, under the {tol.MIN_SIZE_MM} mm floor")
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dup = np.flatnonzero(steps <= tol.DUPLICATE_POINT_REL * size)
    if dup.size:
        raise PartGraphError(f"{where}.points[{dup[0] + 1}]", "repeats the previous point")
    normal = np.asarray(t.plane.normal)
    off = np.abs((pts - np.asarray(t.plane.origin)) @ normal)
    bad = np.flatnonzero(off > tol.PLANARITY_REL * max(size, 1.0) + 1e-9)
    if bad.size:
        raise PartGraphError(f"{where}.points[{bad[0]}]", f"lies {off[bad[0]]:.4g} mm off the trajectory plane")
    if t.curve is CurveKind.LINE:
        d = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
        rel = pts - pts[0]
        dev = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
        bad = np.flatnonzero(dev > tol.COLLINEAR_REL * max(size, 1.0) + 1e-9)
        if bad.size:
            raise PartGraphError(
                f"{where}.points[{bad[0]}]",
                f'lies {dev[bad[0]]:.4g} mm off the straight line (use curve "spline" for a curved axis)',
            )
        along = rel @ d
        if np.any(np.diff(along) <= 0):
            raise PartGraphError(f"{where}.points", "a straight trajectory must run one way, first point to last")
