"""Print preparation: the parts fused into watertight solids on the bed, optionally hollow.

``prepare_print`` builds the graph, then:

1. **Fuses** the parts. Parts that touch fuse into one solid; a model whose parts do not
   all touch (a handle the photo left loose) fuses into several, and each of those, with
   the parts it is made of, is printed as its own object: hollowed, cut flat and placed
   on the bed on its own, the objects laid out in a row :data:`LAYOUT_GAP_MM` apart,
   largest first.
2. **Hollows** each object (``shell_mm``). OpenCascade's thick-solid offset fails on
   fused swept parts, so the cavity is built from the sweeps themselves: for each part thick enough
   (its smallest half-size at least three walls), the same axis trimmed by the wall
   at its ends, swept with the profile shrunk by the wall (by the wall over the cosine
   of the side's slope, so a tapered side keeps its normal thickness). Each cavity is
   clipped to its own part (the other parts, except those attached below it, are cut out of
   it), so every cavity stays a wall away from the outside and from every other cavity;
   what a child holds inside its parent's cavity (a handle's buried end) is hollowed away
   with it, so a mug's inside is smooth. A vessel, the circle-profile
   part whose upright end cap is its object's top, keeps its cavity open through that
   cap: cups, mugs, vases and lamp shades are open at the top. A wall too thick to
   hollow any part is reported among the ``thin`` warnings.
3. **Places each object on the bed**: its lowest point at z = 0 and its footprint centred on
   x = y = 0 (a row of objects: the row's footprint), upright as the graph stands (Z up). With ``base="auto"``, when the flat
   faces on the bed add up to less than :data:`MIN_CONTACT_MM2` (a cylinder lying on its
   side touches along a line), the bottom is cut flat at the lowest height, in steps of
   :data:`BASE_STEP_MM`, whose section has that area.
4. **Checks thickness**: every part's thinnest cross-section (and, when hollow, the
   wall) against ``min_wall_mm``, reported with the part, where along it and the point.

Writes ``print.stl`` (every object), ``print.3mf`` (one object per printed object, whose
volumes are its named parts, each clipped to the print; a slicer drops each object on
the bed by itself and keeps the parts of one together) and ``print.json`` (the report),
atomically.

build123d's booleans return a Solid, a Compound or a ShapeList of solids; every result
here goes through :func:`_solids` or :func:`_joined`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from autosweep_cad.errors import BadInputError, SweepError
from autosweep_cad.graph import Circle, Part, PartGraph
from autosweep_cad.solids.build import half_sizes, section_wire, sweep_section

if TYPE_CHECKING:
    from build123d import Compound, Location, Solid

__all__ = ["PRINT_FILES", "Base", "PrintOptions", "PrintReport", "make_print", "prepare_print"]

PRINT_FILES = ("print.stl", "print.3mf", "print.json")
#: Flat area on the bed below which ``base="auto"`` cuts the bottom flat, mm^2.
MIN_CONTACT_MM2 = 20.0
#: ``base="auto"`` raises the cut in steps of one first layer, mm.
BASE_STEP_MM = 0.2
#: ``base="auto"`` cuts at most this fraction of the height.
MAX_BASE_CUT_REL = 0.1
#: A part is hollowed when its smallest half-size is at least this many walls (a mug's
#: handle stays solid at a 2 mm wall; its body does not).
HOLLOW_MIN_WALLS = 3.0
#: Stations of the inner scale law along a hollowed part.
INNER_LAW_STATIONS = 48
#: Gap between the objects of a print laid out in a row, mm.
LAYOUT_GAP_MM = 5.0


class Base(str, Enum):
    AUTO = "auto"  #: cut the bottom flat when too little of it touches the bed
    NONE = "none"  #: leave the bottom as modeled


@dataclass(frozen=True)
class PrintOptions:
    """``shell_mm``: wall of a hollow print (None: solid); ``open_top``: open a vessel's
    top when hollow; ``min_wall_mm``: thinnest wall or feature the check accepts."""

    shell_mm: float | None = None
    base: Base = Base.AUTO
    open_top: bool = True
    min_wall_mm: float = 0.8

    def check(self) -> PrintOptions:
        if self.shell_mm is not None and not (math.isfinite(self.shell_mm) and self.shell_mm > 0):
            raise BadInputError("--shell", f"must be a wall thickness in mm > 0 (got {self.shell_mm})")
        if not (math.isfinite(self.min_wall_mm) and self.min_wall_mm >= 0):
            raise BadInputError("--min-wall", f"must be a thickness in mm >= 0 (got {self.min_wall_mm})")
        try:
            base = Base(self.base)
        except ValueError:
            raise BadInputError("--base", f"must be auto or none (got {self.base!r})") from None
        return replace(self, base=base)


@dataclass
class PrintReport:
    """What ``prepare_print`` did; ``thin`` lists the features under the minimum wall (and a
    wall too thick to hollow anything); ``objects`` the part names of each printed object,
    in the row's order (largest first)."""

    name: str
    volume_mm3: float = 0.0
    size_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bodies: int = 1
    shell_mm: float | None = None
    hollowed: list[str] = field(default_factory=list)
    left_solid: list[str] = field(default_factory=list)
    opened: str | None = None
    contact_mm2: float = 0.0
    base_cut_mm: float = 0.0
    thin: list[str] = field(default_factory=list)
    objects: list[list[str]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    def summary(self) -> str:
        x, y, z = self.size_mm
        text = f"'{self.name}' for printing: {x:.1f} x {y:.1f} x {z:.1f} mm, {self.volume_mm3 / 1000:.1f} cm^3"
        if self.shell_mm is not None:
            text += f", hollow ({self.shell_mm:g} mm wall; {', '.join(self.hollowed) or 'no part'} hollowed"
            text += f", open at the top of {self.opened})" if self.opened else ")"
        text += f", {self.contact_mm2:.0f} mm^2 on the bed"
        if self.base_cut_mm:
            text += f" after cutting {self.base_cut_mm:.2f} mm flat"
        if len(self.objects) > 1:
            groups = " | ".join(", ".join(names) for names in self.objects)
            text += f"; {len(self.objects)} separate objects (parts that do not touch): {groups}"
        if self.bodies != max(len(self.objects), 1):
            text += f"; {self.bodies} separate bodies"
        return text + (f"; {len(self.thin)} thin feature(s)" if self.thin else "")

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "volume_mm3": self.volume_mm3,
            "size_mm": list(self.size_mm),
            "bodies": self.bodies,
            "shell_mm": self.shell_mm,
            "hollowed": self.hollowed,
            "left_solid": self.left_solid,
            "opened": self.opened,
            "contact_mm2": self.contact_mm2,
            "base_cut_mm": self.base_cut_mm,
            "thin": self.thin,
            "objects": self.objects,
        }


# --------------------------------------------------------------------------- booleans


def _solids(result) -> list[Solid]:
    """Every solid of a boolean's result: build123d returns None, a Solid, a Compound or a
    ShapeList (lower-dimensional leftovers, such as the faces two touching solids share,
    are dropped)."""
    from build123d import Solid

    if result is None:
        return []
    if isinstance(result, Solid):
        return [result]
    if isinstance(result, list):  # ShapeList
        return [s for item in result for s in _solids(item)]
    return list(result.solids())


def _joined(result, what: str) -> Solid | Compound:
    """A boolean's result as one shape: its solid, or a Compound of its solids."""
    from build123d import Compound

    solids = _solids(result)
    if not solids:
        raise SweepError(what, "the boolean operation left no solid")
    return solids[0] if len(solids) == 1 else Compound(solids)


def _volume(result) -> float:
    return float(sum(abs(s.volume) for s in _solids(result)))


# --------------------------------------------------------------------------- cavities


def _vessel(parts: list[Part], solids: dict[str, Solid]) -> tuple[Part, bool] | None:
    """The part whose upright circular end cap is the top of ``parts`` (one printed
    object), and which end it is (True: the trajectory's last point)."""
    from autosweep_cad.graph.axis import sweep_path

    boxes = [solids[p.name].bounding_box(optimal=False) for p in parts]
    top = max(float(np.max(_part_z(p))) for p in parts)
    size = max(max(b.size.X, b.size.Y, b.size.Z) for b in boxes)
    for p in parts:
        if not isinstance(p.profile, Circle):
            continue
        t = sweep_path(p).samples.tangents
        for at_end, tangent, point in ((True, t[-1], p.trajectory.points[-1]), (False, -t[0], p.trajectory.points[0])):
            if tangent[2] > 0.999 and abs(point[2] - top) <= 1e-4 * size:
                return p, at_end
    return None


def _descendants(graph: PartGraph, name: str) -> set[str]:
    """Every part attached below ``name`` (children, their children, ...)."""
    out, todo = set(), [name]
    while todo:
        n = todo.pop()
        for p in graph.parts:
            if p.parent == n and p.name not in out:
                out.add(p.name)
                todo.append(p.name)
    return out


def _part_z(part: Part) -> np.ndarray:
    """Z of the part's mesh vertices (the exact extent of its solid, to the mesh deflection)."""
    from autosweep_cad.graph.tube import mesh_part

    return mesh_part(part).vertices[:, 2]


def _cavity(part: Part, wall: float, open_end: bool | None) -> Solid | Compound | None:
    """The part's inside, a wall in from its sides and its closed ends (None: too thin).

    ``open_end``: True/False opens the last/first end cap (the cavity runs through it).
    """
    from build123d import Edge, Plane, Solid

    from autosweep_cad.graph.axis import scale_law, sweep_path

    sp = sweep_path(part)
    s = sp.samples
    length = float(s.arclength[-1])
    if length <= 2 * wall + 1e-6:
        return None
    hw, hh = half_sizes(part)
    frac = s.arclength / length
    # Outer half-sizes along the axis, and the slope of the side (for the normal wall).
    outer = np.minimum(hw, hh) * sp.scale
    slope = np.gradient(np.maximum(hw, hh) * sp.scale, s.arclength)
    t_eff = wall * np.sqrt(1.0 + slope**2)
    if float((outer - HOLLOW_MIN_WALLS * wall).min()) < 0:
        return None
    f0 = 0.0 if open_end is False else wall / length
    f1 = 1.0 if open_end is True else 1.0 - wall / length
    edge = Edge(sp.edge).trim(f0, f1)
    stations = np.linspace(0.0, 1.0, INNER_LAW_STATIONS)
    at = f0 + stations * (f1 - f0)
    scale = np.interp(at, frac, sp.scale)
    te = np.interp(at, frac, t_eff)
    inner_w, inner_h = hw * scale - te, hh * scale - te
    law_values = np.minimum(inner_w / inner_w[0], inner_h / inner_h[0])
    section = section_wire(part, edge, inner_w[0], inner_h[0])
    law = None if np.ptp(law_values) <= 1e-9 else scale_law(edge.wrapped, law_values, stations)
    swept = sweep_section(part, edge, section, law, what="the part's cavity")
    if swept.volume < 0:
        assert swept.wrapped is not None  # a swept solid is never empty
        swept = Solid(swept.wrapped.Reversed())
    cavity: Solid | Compound = swept
    if open_end is not None:
        # A plug through the open cap, so the cut leaves no skin there.
        end = 1.0 if open_end else 0.0
        point, tangent = edge.position_at(end), edge.tangent_at(end) * (1 if open_end else -1)
        r = float(min(inner_w[-1 if open_end else 0], inner_h[-1 if open_end else 0]))
        plane = Plane(origin=point - tangent * wall, z_dir=tangent)
        plug = Solid.make_cylinder(r, 3 * wall + 1.0, plane)
        cavity = _joined(cavity.fuse(plug), f"{part.name}'s cavity")
    return cavity


# --------------------------------------------------------------------------- the print


@dataclass
class _Object:
    """One printed object: its parts, its shape and the move that put them on the bed."""

    names: list[str]
    shape: Solid | Compound
    shift: Location | None = None


def _overlaps(a: Solid | Compound, b: Solid | Compound) -> bool:
    ba, bb = a.bounding_box(optimal=False), b.bounding_box(optimal=False)
    return all(tuple(ba.min)[i] <= tuple(bb.max)[i] and tuple(bb.min)[i] <= tuple(ba.max)[i] for i in range(3))


def _bed_contact(shape) -> float:
    """Area of the flat faces the shape stands on (planar, facing down, at z = 0)."""
    box = shape.bounding_box(optimal=False)
    bottom, size = 0.0, max(box.size.X, box.size.Y, box.size.Z)
    area = 0.0
    for face in shape.faces():
        if face.geom_type.name != "PLANE":
            continue
        normal = face.normal_at(face.center())
        if normal.Z < -0.999999 and abs(face.center().Z - bottom) <= 1e-6 * max(size, 1.0):
            area += face.area
    return float(area)


def _section_area(shape, z: float) -> float:
    """Area of the shape's section by the horizontal plane at height ``z``."""
    from build123d import Plane

    section = shape.intersect(Plane.XY.offset(z))
    items = [] if section is None else section if isinstance(section, list) else [section]
    return float(sum(f.area for item in items for f in item.faces()))


def _objects(graph: PartGraph, names: list[str], solids: dict[str, Solid]) -> list[_Object]:
    """The parts fused, one object per solid of the fusion (the parts that touch)."""
    first, others = solids[names[0]], [solids[n] for n in names[1:]]
    if not others:
        return [_Object(names, first)]
    bodies = [b.clean() for b in _solids(first.fuse(*others))]
    if not bodies:
        raise SweepError("the print", "fusing the parts left no solid")
    if len(bodies) == 1:
        return [_Object(names, bodies[0])]
    groups: list[list[str]] = [[] for _ in bodies]
    for n in names:
        groups[_home(graph.part(n), solids[n], bodies)].append(n)
    return [_Object(group, body) for group, body in zip(groups, bodies) if group]


def _home(part: Part, solid: Solid, bodies: list[Solid]) -> int:
    """Index of the fused body the part is part of: the one that holds the middle of its
    axis (inside the part, since every profile is centred on the axis)."""
    from autosweep_cad.graph.axis import sweep_path

    near = [k for k, b in enumerate(bodies) if _overlaps(solid, b)]
    if len(near) == 1:
        return near[0]
    points = sweep_path(part).samples.points
    middle = tuple(float(c) for c in points[len(points) // 2])
    holding = [k for k in near if bodies[k].is_inside(middle)]
    if len(holding) == 1:
        return holding[0]
    if not near:  # only numerically outside every box
        return min(range(len(bodies)), key=lambda k: solid.distance(bodies[k]))
    return max(near, key=lambda k: _volume(solid.intersect(bodies[k])))


def _clipped_cavity(
    graph: PartGraph, name: str, names: list[str], solids: dict[str, Solid], wall: float, opening: bool | None
) -> Solid | Compound | None:
    """The part's cavity less the other parts of its object but those attached below it
    (None: too thin, or nothing left)."""
    cavity = _cavity(graph.part(name), wall, opening)
    below = _descendants(graph, name)
    for other in names:
        if cavity is not None and other != name and other not in below and _overlaps(cavity, solids[other]):
            rest = _solids(cavity.cut(solids[other]))
            cavity = None if not rest else _joined(rest, f"{name}'s cavity")
    return cavity


def _hollow(graph: PartGraph, obj: _Object, solids: dict[str, Solid], options: PrintOptions, report: PrintReport):
    """Cut the cavities of the object's parts out of its shape (see the module's step 2)."""
    assert options.shell_mm is not None
    wall = options.shell_mm
    vessel = _vessel([graph.part(n) for n in obj.names], solids) if options.open_top else None
    fused = obj.shape
    for name in obj.names:
        opening = vessel[1] if vessel is not None and vessel[0].name == name else None
        cavity = _clipped_cavity(graph, name, obj.names, solids, wall, opening)
        if cavity is None:
            report.left_solid.append(name)
            continue
        fused = _joined(fused.cut(cavity), f"hollowing {name}")
        report.hollowed.append(name)
        if opening is not None:
            report.opened = name if report.opened is None else f"{report.opened}, {name}"
    obj.shape = fused.clean()


def _place(obj: _Object, options: PrintOptions) -> tuple[float, float]:
    """Put the object on the bed, centred on x = y = 0, its base cut flat when
    ``base="auto"`` finds too little of it on the bed; returns (contact mm^2, base cut mm)."""
    from build123d import Box, Location, Pos

    bb = obj.shape.bounding_box()
    shift: Location = Pos(-bb.center().X, -bb.center().Y, -bb.min.Z)
    fused = obj.shape.moved(shift)
    contact = _bed_contact(fused)
    cut = 0.0
    if options.base is Base.AUTO and contact < MIN_CONTACT_MM2:
        height = fused.bounding_box(optimal=False).size.Z
        for h in np.arange(BASE_STEP_MM, MAX_BASE_CUT_REL * height, BASE_STEP_MM):
            if _section_area(fused, float(h)) >= MIN_CONTACT_MM2:
                cut = float(h)
                break
        if cut > 0:
            b = fused.bounding_box(optimal=False)
            below = Box(b.size.X + 2, b.size.Y + 2, cut + 1).locate(
                Location((b.center().X, b.center().Y, cut - (cut + 1) / 2))
            )
            fused = _joined(fused.cut(below), f"cutting the base of {', '.join(obj.names)}").moved(Pos(0, 0, -cut))
            shift = Pos(0, 0, -cut) * shift
            contact = _bed_contact(fused)
    obj.shape, obj.shift = fused, shift
    return contact, cut


def _lay_out(objects: list[_Object]) -> None:
    """Objects side by side along x, :data:`LAYOUT_GAP_MM` apart, the row centred on x = 0."""
    from build123d import Pos

    boxes = [o.shape.bounding_box() for o in objects]
    starts, x = [], 0.0
    for b in boxes:
        starts.append(x - b.min.X)
        x += b.size.X + LAYOUT_GAP_MM
    width = x - LAYOUT_GAP_MM
    for o, dx in zip(objects, starts):
        assert o.shift is not None  # placed on the bed first
        move = Pos(dx - width / 2, 0, 0)
        o.shape = o.shape.moved(move)
        o.shift = move * o.shift


def make_print(graph: PartGraph, options: PrintOptions = PrintOptions()):
    """The print as (shape, {part name: its piece of the print}, report), on the bed.

    The shape is one Solid when the parts fuse into one; otherwise a Compound of the
    objects laid out in a row (``report.objects`` names their parts)."""
    from build123d import Compound

    from autosweep_cad.solids.build import build_model

    options = options.check()
    report = PrintReport(name=graph.name, shell_mm=options.shell_mm)
    model = build_model(graph)
    solids = {bp.name: bp.solid for bp in model.parts}
    names = list(solids)
    objects = _objects(graph, names, solids)
    for obj in objects:
        if options.shell_mm is not None:
            _hollow(graph, obj, solids, options, report)
        contact, cut = _place(obj, options)
        report.contact_mm2 += contact
        report.base_cut_mm = max(report.base_cut_mm, cut)
    if len(objects) > 1:
        objects.sort(key=lambda o: -_volume(o.shape))
        _lay_out(objects)
    report.hollowed = [n for n in names if n in report.hollowed]
    report.left_solid = [n for n in names if n in report.left_solid]
    pieces: dict[str, Solid | Compound] = {}
    offsets = {}
    for obj in objects:
        assert obj.shift is not None
        for n in obj.names:
            offsets[n] = np.array([obj.shift.position.X, obj.shift.position.Y, obj.shift.position.Z])
            # An object of one part is all that part's piece (no boolean needed).
            piece = obj.shape if len(obj.names) == 1 else solids[n].moved(obj.shift).intersect(obj.shape)
            if _volume(piece) > 0:
                pieces[n] = _joined(piece, n)
    bodies = [s for o in objects for s in _solids(o.shape)]
    fused = objects[0].shape if len(objects) == 1 else Compound(bodies)
    bb = fused.bounding_box()
    report.size_mm = (float(bb.size.X), float(bb.size.Y), float(bb.size.Z))
    report.volume_mm3 = float(abs(fused.volume))
    report.bodies = len(bodies)
    report.objects = [list(o.names) for o in objects]
    report.thin = _thin_features(graph, options, offsets, hollowed=bool(report.hollowed))
    return fused, pieces, report


def _thin_features(
    graph: PartGraph, options: PrintOptions, offsets: dict[str, np.ndarray], *, hollowed: bool
) -> list[str]:
    """Parts thinner than the minimum anywhere along them, a wall under it, and a wall
    too thick to hollow any part."""
    from autosweep_cad.graph.axis import sweep_path

    out = []
    limit = options.min_wall_mm
    if options.shell_mm is not None and options.shell_mm < limit:
        out.append(f"shell: the {options.shell_mm:g} mm wall is thinner than the {limit:g} mm minimum")
    if options.shell_mm is not None and not hollowed:
        out.append(
            f"shell: the {options.shell_mm:g} mm wall hollows no part (a part is hollowed when its smallest "
            f"half-size is at least {HOLLOW_MIN_WALLS:g} walls); the print is solid"
        )
    for p in graph.parts:
        sp = sweep_path(p)
        thickness = 2 * min(half_sizes(p)) * sp.scale
        i = int(np.argmin(thickness))
        if thickness[i] < limit:
            x, y, z = sp.samples.points[i] + offsets[p.name]
            at = sp.samples.arclength[i] / sp.samples.arclength[-1]
            out.append(
                f"{p.name}: {thickness[i]:.3g} mm thick at {at:.0%} of its length (x={x:.1f}, y={y:.1f}, z={z:.1f} mm), "
                f"under the {limit:g} mm minimum"
            )
    return out


def prepare_print(graph: PartGraph, out: Path, options: PrintOptions = PrintOptions()) -> PrintReport:
    """Make the print and write ``print.stl``, ``print.3mf`` and ``print.json`` into ``out``."""
    from autosweep_cad.files.export import write_3mf, write_stl
    from autosweep_cad.solids.mesh import deflection_for, mesh_solid
    from autosweep_cad.staging import check_output_dir, staged_dir

    out = check_output_dir(Path(out))
    fused, pieces, report = make_print(graph, options)
    mesh = mesh_solid(fused, graph.name)
    # Several objects are meshed at the deflection of the whole print (a small loose part
    # at its own would be meshed a hundred times finer than the rest, and slowly).
    deflection = deflection_for(fused) if len(report.objects) > 1 else None
    piece_meshes = [(n, mesh_solid(s, n, deflection)) for n, s in pieces.items()]
    colors = [graph.part(n).color for n in pieces]
    index = {n: k for k, n in enumerate(pieces)}
    objects = None
    if len(report.objects) > 1:
        objects = [
            (f"{graph.name}_{k + 1}", [index[n] for n in names if n in index]) for k, names in enumerate(report.objects)
        ]
    with staged_dir(out) as stage:
        write_stl([(graph.name, mesh)], stage / "print.stl", title=f"{graph.name} print")
        write_3mf(piece_meshes, colors, stage / "print.3mf", title=graph.name, objects=objects)
        (stage / "print.json").write_text(json.dumps(report.to_dict(), indent=1) + "\n")
    report.files = [out / n for n in PRINT_FILES]
    return report
