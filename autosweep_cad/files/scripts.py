"""Part graph -> standalone parametric scripts: ``model_build123d.py``, ``model_cadquery.py``.

Each script needs only its own library (build123d, or CadQuery; both bring the OCP
kernel bindings) and rebuilds the same solids as :mod:`autosweep_cad.solids.build`, then
writes a STEP file with one named part per solid. The named parameters of every part
(profile size, axis start, direction and length or spline points, scale law, colour)
sit at the top of the script, so a user edits numbers, not code.

The sweep is the one ``build.py`` makes: the true profile swept along a single-edge
path, the frame held by the trajectory plane's normal (binormal mode), and a varying
scale as one C2 law through the frames. The libraries sweep a fixed profile natively (their
default corrected-Frenet frame is the plane-held frame for a planar axis); neither has a
scale law, so for a varying scale the scripts make that one call into OCP themselves
(``BRepOffsetAPI_MakePipeShell.SetLaw``), the same call ``build.py`` makes.
"""

from __future__ import annotations

import math
from pathlib import Path

from autosweep_cad import __version__
from autosweep_cad.errors import ExportError
from autosweep_cad.graph import Circle, CurveKind, Part, PartGraph, RelationKind
from autosweep_cad.graph.model import floor_height

__all__ = ["SCRIPT_FILENAMES", "build123d_script", "cadquery_script", "write_scripts"]

SCRIPT_FILENAMES = ("model_build123d.py", "model_cadquery.py")


def _num(x: float) -> str:
    """A float as short Python text that reads back to the same double."""
    x = float(x)
    if x == 0:
        return "0.0"
    return repr(x)


def _vec(v) -> str:
    return "(" + ", ".join(_num(c) for c in v) + ")"


def _part_params(part: Part) -> str:
    """The parameter block of one part, as a Python dict literal."""
    lines = [f"    # {part.kind.value}" + (f", attached to {part.parent}" if part.parent else "")]
    prof = part.profile
    if isinstance(prof, Circle):
        lines.append(f'    "profile": "circle", "radius": {_num(prof.radius)},')
    else:
        lines.append(
            f'    "profile": "rectangle", "width": {_num(prof.width)}, "height": {_num(prof.height)}, '
            f'"angle_deg": {_num(prof.angle_deg)},'
        )
    pts = part.trajectory.points
    start = pts[0]
    lines.append(f'    "start": {_vec(start)},  # placement: the axis starts here')
    if part.trajectory.curve is CurveKind.LINE or len(pts) == 2:
        d = [b - a for a, b in zip(pts[0], pts[-1])]
        length = math.sqrt(sum(c * c for c in d))
        lines.append(f'    "direction": {_vec([c / length for c in d])},')
        lines.append(f'    "length": {_num(length)},')
    else:
        rel = [[b - a for a, b in zip(start, p)] for p in pts]
        body = ",\n        ".join(_vec(p) for p in rel)
        lines.append(f'    "spline": [  # points the axis passes through, relative to start\n        {body},\n    ],')
    lines.append(f'    "plane_normal": {_vec(part.trajectory.plane.normal)},  # the axis lies in this plane')
    lines.append(f'    "scales": [{", ".join(_num(s) for s in part.scales)}],  # profile scale, start to end')
    lines.append(f'    "color": {part.color!r},')
    return "{\n" + "\n".join(lines) + "\n}"


#: The order the relation blocks are written in: a same-floor block places its members'
#: starts from their directions, so it comes after the blocks that set directions.
_RELATION_ORDER = (RelationKind.COAXIAL, RelationKind.PARALLEL, RelationKind.SAME_FLOOR)


def _relations(graph: PartGraph) -> list[str]:
    """Each relation as expressions of the parameters above it: coaxial members' starts
    and directions from their anchor's (moving or turning the anchor carries the stack),
    parallel members' directions from their anchor's, and same-floor members' starts
    from one floor height (each member's lowest axis point on it)."""
    out = []
    floors = 0
    for r in sorted(graph.relations, key=lambda r: _RELATION_ORDER.index(r.kind)):
        if r.kind is RelationKind.PARALLEL:
            out.append(_parallel_block(graph, r.parts))
        elif r.kind is RelationKind.SAME_FLOOR:
            out.append(_floor_block(graph, r.parts, f"FLOOR_{floors}"))
            floors += 1
        else:
            out.append(_coaxial_block(graph, r.parts))
    return out


def _direction(part: Part) -> list[float]:
    a0, a1 = part.trajectory.points[0], part.trajectory.points[-1]
    d = [q - p for p, q in zip(a0, a1)]
    n = math.sqrt(sum(c * c for c in d))
    return [c / n for c in d]


def _parallel_block(graph: PartGraph, parts: tuple[str, ...]) -> str:
    a = graph.part(parts[0])
    A = a.name.upper()
    d = _direction(a)
    lines = [
        f"# Parallel to {a.name}: {', '.join(parts[1:])} keep its direction, so editing",
        f'# {A}["direction"] turns them all (each about its own start).',
    ]
    for name in parts[1:]:
        sign = "" if sum(p * q for p, q in zip(d, _direction(graph.part(name)))) >= 0 else "-"
        lines.append(f'{name.upper()}["direction"] = tuple({sign}c for c in {A}["direction"])')
    return "\n".join(lines)


def _floor_block(graph: PartGraph, parts: tuple[str, ...], floor: str) -> str:
    lines = [
        f"# Same floor: {', '.join(parts)} stand on z = {floor} (the lowest point of each",
        f"# one's axis). Their starts' heights follow {floor}, so editing it moves them all,",
        "# and a member made longer or turned keeps its lowest point on the floor.",
        f"{floor} = {_num(floor_height(graph.part(parts[0])))}",
    ]
    for name in parts:
        m = graph.part(name)
        M = name.upper()
        if m.trajectory.curve is CurveKind.LINE or len(m.trajectory.points) == 2:
            low = f'min(0.0, {M}["length"] * {M}["direction"][2])'
        else:
            low = f'min(p[2] for p in {M}["spline"])'
        lines.append(f'{M}["start"] = ({M}["start"][0], {M}["start"][1], {floor} - {low})')
    return "\n".join(lines)


def _coaxial_block(graph: PartGraph, parts: tuple[str, ...]) -> str:
    """Coaxial members' starts and directions as expressions of their anchor's."""
    a = graph.part(parts[0])
    a0 = a.trajectory.points[0]
    d = _direction(a)
    A = a.name.upper()
    lines = [
        f"# Coaxial with {a.name}: {', '.join(parts[1:])} lie on its axis line. Their starts and",
        f'# directions follow {A}["start"] and {A}["direction"], so editing those moves them all.',
    ]
    for name in parts[1:]:
        m = graph.part(name)
        m0, m1 = m.trajectory.points[0], m.trajectory.points[-1]
        along = sum((q - p) * c for p, q, c in zip(a0, m0, d))
        sign = "" if sum((q - p) * c for p, q, c in zip(m0, m1, d)) >= 0 else "-"
        M = name.upper()
        lines.append(f'{M}["direction"] = tuple({sign}c for c in {A}["direction"])')
        lines.append(f'{M}["start"] = tuple(s + {_num(along)} * c for s, c in zip({A}["start"], {A}["direction"]))')
    return "\n".join(lines)


def _params(graph: PartGraph) -> str:
    out = []
    for p in graph.parts:
        out.append(f"{p.name.upper()} = {_part_params(p)}")
    out.extend(_relations(graph))
    table = ",\n".join(f"    {p.name!r}: {p.name.upper()}" for p in graph.parts)
    out.append(f"PARTS = {{\n{table},\n}}")
    return "\n\n".join(out)


_HEADER = '''"""{name}: {count} part(s), rebuilt with {library} alone.

Written by autosweep-cad {version} from the part graph. Each part is a circle or a
rectangle swept along a straight or spline axis that lies in a plane, scaled frame by
frame along it. Change the parameters below and run:

    python {filename} [OUT.step]        (default: {default_out})

Units are millimetres, Z up.
"""

import math
import sys

{imports}

# --------------------------------------------------------------------------- parameters

{params}

'''

_LAW = '''
def scale_law(path, scales):
    """A C2 law of the profile scale over the path's parameter, frames even in arc length."""
    arr = TColgp_Array1OfPnt2d(1, len(scales))
    for i, s in enumerate(scales):
        arr.SetValue(i + 1, gp_Pnt2d({param_at}, s))
    law = Law_Interpol()
    law.Set(arr, False)
    return law


def pipe(section, path, binormal, scales):
    """Sweep ``section`` along ``path`` with the frame held by ``binormal``, scaled by a law.

    {library} sweeps a fixed section natively but has no scale law, so this one call
    goes to the OpenCascade kernel (OCP) that {library} is built on.
    """
    shell = BRepOffsetAPI_MakePipeShell({wire_of_path})
    shell.SetMode(gp_Dir(*binormal))
    shell.SetTransitionMode(BRepBuilderAPI_TransitionMode.BRepBuilderAPI_RoundCorner)
    shell.SetLaw(section.wrapped, scale_law(path, scales), False, False)
    shell.Build()
    if not shell.IsDone() or not shell.MakeSolid():
        raise RuntimeError("the sweep failed")
    return {solid_of}(shell.Shape())
'''

_B123D = """from build123d import Color, Compound, Edge, Plane, Solid, Transition, Unit, Vector, Wire, export_step
from OCP.BRepBuilderAPI import BRepBuilderAPI_TransitionMode
from OCP.BRepOffsetAPI import BRepOffsetAPI_MakePipeShell
from OCP.gp import gp_Dir, gp_Pnt2d
from OCP.Law import Law_Interpol
from OCP.TColgp import TColgp_Array1OfPnt2d"""

_B123D_BODY = '''

# --------------------------------------------------------------------------- model


def axis(p):
    """The part's axis: one straight or spline edge."""
    start = Vector(*p["start"])
    if "spline" not in p:
        return Edge.make_line(start, start + Vector(*p["direction"]) * p["length"])
    return Edge.make_spline([start + Vector(*q) for q in p["spline"]])


def section(p, path, size=1.0):
    """The profile at the start of the axis, perpendicular to it, ``size`` times as big."""
    tangent = path.tangent_at(0)
    binormal = Vector(*p["plane_normal"])
    across = binormal.cross(tangent).normalized()
    if p["profile"] == "circle":
        return Wire.make_circle(p["radius"] * size, Plane(origin=path.position_at(0), x_dir=across, z_dir=tangent))
    a = math.radians(p["angle_deg"])
    x_dir = across * math.cos(a) + binormal.normalized() * math.sin(a)
    return Wire.make_rect(p["width"] * size, p["height"] * size, Plane(origin=path.position_at(0), x_dir=x_dir, z_dir=tangent))


def srgb(hex_color):
    """#rrggbb (sRGB) -> build123d's linear Color, so STEP stores the sRGB given."""
    lin = []
    for i in (1, 3, 5):
        c = int(hex_color[i : i + 2], 16) / 255.0
        lin.append(c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4)
    return Color(*lin)


def make_part(name, p):
    path = axis(p)
    scales = p["scales"]
    if max(scales) - min(scales) <= 1e-12 * max(scales):
        # A fixed section: build123d's own sweep. Its default (corrected Frenet) frame
        # is the plane-held frame for an axis that lies in a plane.
        solid = Solid.sweep(section(p, path, scales[0]), path, transition=Transition.ROUND)
    else:
        solid = pipe(section(p, path), path, p["plane_normal"], scales)
    if solid.volume < 0:
        solid = Solid(solid.wrapped.Reversed())
    solid.label = name
    if p["color"]:
        solid.color = srgb(p["color"])
    return solid


def make_model():
    """One flat compound of named solids (the same structure autosweep writes)."""
    model = Compound(children=[make_part(name, p) for name, p in PARTS.items()])
    model.label = MODEL_NAME
    return model


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "{default_out}"
    model = make_model()
    export_step(model, out, unit=Unit.MM)
    for solid in model.children:
        print(f"{{solid.label}}: {{solid.volume:.6g}} mm^3")
    print(f"wrote {{out}}")
'''

_CQ = """import cadquery as cq
from OCP.BRepBuilderAPI import BRepBuilderAPI_TransitionMode
from OCP.BRepOffsetAPI import BRepOffsetAPI_MakePipeShell
from OCP.gp import gp_Dir, gp_Pnt2d
from OCP.Law import Law_Interpol
from OCP.TColgp import TColgp_Array1OfPnt2d"""

_CQ_BODY = '''

# --------------------------------------------------------------------------- model


def axis(p):
    """The part's axis: one straight or spline edge."""
    start = cq.Vector(*p["start"])
    if "spline" not in p:
        return cq.Edge.makeLine(start, start + cq.Vector(*p["direction"]) * p["length"])
    return cq.Edge.makeSpline([start + cq.Vector(*q) for q in p["spline"]])


def section(p, path, size=1.0):
    """The profile at the start of the axis, perpendicular to it, ``size`` times as big."""
    tangent = path.tangentAt(0)
    origin = path.positionAt(0)
    binormal = cq.Vector(*p["plane_normal"])
    across = binormal.cross(tangent).normalized()
    if p["profile"] == "circle":
        return cq.Wire.makeCircle(p["radius"] * size, origin, tangent)
    a = math.radians(p["angle_deg"])
    x_dir = across * math.cos(a) + binormal.normalized() * math.sin(a)
    plane = cq.Plane(origin=origin, xDir=x_dir, normal=tangent)
    w, h = 0.5 * p["width"] * size, 0.5 * p["height"] * size
    corners = [plane.toWorldCoords((x, y)) for x, y in ((-w, -h), (w, -h), (w, h), (-w, h))]
    return cq.Wire.makePolygon(corners, close=True)


def make_part(name, p):
    path = axis(p)
    scales = p["scales"]
    if max(scales) - min(scales) <= 1e-12 * max(scales):
        # A fixed section: CadQuery's own sweep. Its default (corrected Frenet) frame
        # is the plane-held frame for an axis that lies in a plane.
        solid = cq.Solid.sweep(section(p, path, scales[0]), [], path, transitionMode="round")
    else:
        solid = pipe(section(p, path), path, p["plane_normal"], scales)
    if solid.Volume() < 0:
        solid = cq.Solid(solid.wrapped.Reversed())
    return solid


def make_assembly():
    """A flat assembly: one named, coloured solid per part."""
    assy = cq.Assembly(name=MODEL_NAME)
    for name, p in PARTS.items():
        color = cq.Color(*(int(p["color"][i : i + 2], 16) / 255.0 for i in (1, 3, 5))) if p["color"] else None
        assy.add(make_part(name, p), name=name, color=color)
    return assy


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "{default_out}"
    assy = make_assembly()
    assy.export(out, exportType="STEP")  # Assembly.save is deprecated (FutureWarning)
    for name, p in PARTS.items():
        print(f"{{name}}: {{make_part(name, p).Volume():.6g}} mm^3")
    print(f"wrote {{out}}")
'''


def _script(graph: PartGraph, *, library: str, filename: str, imports: str, body: str, law: dict[str, str]) -> str:
    default_out = Path(filename).stem + ".step"
    head = _HEADER.format(
        name=graph.name,
        count=len(graph.parts),
        library=library,
        version=__version__,
        filename=filename,
        default_out=default_out,
        imports=imports,
        params=f"MODEL_NAME = {graph.name!r}\n\n" + _params(graph),
    )
    return head + _LAW.format(library=library, **law) + body.format(default_out=default_out)


def build123d_script(graph: PartGraph) -> str:
    """A standalone build123d script that rebuilds ``graph`` and writes a STEP file."""
    return _script(
        graph,
        library="build123d",
        filename="model_build123d.py",
        imports=_B123D,
        body=_B123D_BODY,
        law={
            "param_at": "path.param_at(i / (len(scales) - 1))",
            "wire_of_path": "Wire([path]).wrapped",
            "solid_of": "Solid",
        },
    )


def cadquery_script(graph: PartGraph) -> str:
    """A standalone CadQuery script that rebuilds ``graph`` and writes a STEP file."""
    return _script(
        graph,
        library="CadQuery",
        filename="model_cadquery.py",
        imports=_CQ,
        body=_CQ_BODY,
        law={
            "param_at": "path.paramAt(i / (len(scales) - 1))",
            "wire_of_path": "cq.Wire.assembleEdges([path]).wrapped",
            "solid_of": "cq.Solid",
        },
    )


def write_scripts(graph: PartGraph, folder: Path) -> list[str]:
    """Write both scripts into ``folder`` (a staging folder); returns their names."""
    texts = (build123d_script(graph), cadquery_script(graph))
    for name, text in zip(SCRIPT_FILENAMES, texts):
        try:
            (Path(folder) / name).write_text(text, encoding="utf-8")
        except OSError as err:
            raise ExportError(str(Path(folder) / name), f"cannot write script ({err.strerror})") from err
    return list(SCRIPT_FILENAMES)
