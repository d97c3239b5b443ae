"""Part graph -> B-rep solids: each part is its profile swept along its trajectory.

One part is one OpenCascade pipe shell (``BRepOffsetAPI_MakePipeShell``) along a
single-edge path (a line, or an interpolating B-spline through the trajectory points):

* The section is the part's true profile, a circle or a rectangle, placed at the first
  point, perpendicular to the start tangent.
* The frame is held by the trajectory plane's fixed normal (binormal mode). For a planar
  path that is the rotation-minimizing frame, so a rectangle never twists.
* Per-frame scales become one smooth scale law (``Law_Interpol``, C2) over the path's
  parameter, with frame *i* at arc-length fraction ``i / (m - 1)``. Every section stays an
  exact (scaled) circle or rectangle, however many frames there are: 200 frames cost
  about what 2 do, unlike a loft through 200 sections.

Before sweeping, the path and scale law are sampled to refuse sweeps that would fold
onto themselves (a bend tighter than the profile, or the path running back into its
own tube) with a :class:`PartGraphError` naming the part; that is bad input, not a
kernel failure. A kernel failure on a graph that passed is a :class:`SweepError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from autosweep_cad.errors import NothingFoundError, PartGraphError, SweepError
from autosweep_cad.graph import Circle, Part, PartGraph, Rectangle
from autosweep_cad.graph.axis import axis_edge, check_sweep_path, sweep_path

if TYPE_CHECKING:  # build123d pulls in OpenCascade: import it only where it is used.
    from build123d import Compound, Edge, Solid, Wire

__all__ = [
    "BuiltPart",
    "Model",
    "build_model",
    "build_part",
    "build_what_builds",
    "half_sizes",
    "section_wire",
    "sweep_section",
    "trajectory_edge",
]


@dataclass(frozen=True)
class BuiltPart:
    """A part of the graph and the solid built from it."""

    part: Part
    solid: Solid

    @property
    def name(self) -> str:
        return self.part.name


@dataclass(frozen=True)
class Model:
    """The built object: the graph it came from and one solid per part, in graph order."""

    graph: PartGraph
    parts: tuple[BuiltPart, ...]

    def compound(self) -> Compound:
        """One flat, labelled assembly: a compound of named, coloured solids.

        Flat on purpose: STEP writers have lost labels of nested compounds.
        """
        from build123d import Color, Compound

        children = []
        for bp in self.parts:
            solid = bp.solid
            solid.label = bp.name
            if bp.part.color is not None:
                solid.color = Color(*srgb_hex_to_linear(bp.part.color))
            children.append(solid)
        comp = Compound(children=children)
        comp.label = self.graph.name
        return comp


def srgb_hex_to_linear(hex_color: str) -> tuple[float, float, float]:
    """``#rrggbb`` (sRGB, as users write colours) -> linear RGB.

    build123d's ``Color`` is linear and its STEP writer stores the sRGB form, so passing
    the linear value makes the STEP file carry exactly the colour the graph names.
    """
    out = []
    for i in (1, 3, 5):
        c = int(hex_color[i : i + 2], 16) / 255.0
        out.append(c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4)
    return out[0], out[1], out[2]


def trajectory_edge(part: Part) -> Edge:
    """The part's axis as one build123d Edge (line, or interpolating B-spline)."""
    from build123d import Edge

    return Edge(axis_edge(part))


def section_wire(part: Part, edge: Edge, half_width: float, half_height: float) -> Wire:
    """The part's profile shape at the start of ``edge``, perpendicular to its tangent:
    a circle of radius ``half_width``, or a ``2 half_width`` x ``2 half_height``
    rectangle turned by the profile's angle. The build and the print's cavity share it."""
    from build123d import Plane, Vector, Wire

    t0 = edge.tangent_at(0)
    binormal = Vector(*part.trajectory.plane.normal)
    in_plane = binormal.cross(t0)
    if in_plane.length < 1e-9:
        raise PartGraphError(f"{part.name}.trajectory.plane.normal", "is parallel to the trajectory")
    if isinstance(part.profile, Circle):
        return Wire.make_circle(half_width, Plane(origin=edge.position_at(0), x_dir=in_plane, z_dir=t0))
    a = math.radians(part.profile.angle_deg)
    x_dir = in_plane.normalized() * math.cos(a) + binormal.normalized() * math.sin(a)
    return Wire.make_rect(2 * half_width, 2 * half_height, Plane(origin=edge.position_at(0), x_dir=x_dir, z_dir=t0))


def sweep_section(part: Part, edge: Edge, section: Wire, law: Any | None, *, what: str = "") -> Solid:
    """One pipe shell: ``section`` swept along ``edge`` in the trajectory plane's fixed
    binormal frame, scaled by ``law`` (None: the section as it is). Raises SweepError
    naming the part (``what`` says which sweep of it failed: the cavity of a print)."""
    from build123d import Solid, Wire
    from OCP.BRepBuilderAPI import BRepBuilderAPI_TransitionMode
    from OCP.BRepOffsetAPI import BRepOffsetAPI_MakePipeShell
    from OCP.gp import gp_Dir
    from OCP.Standard import Standard_Failure

    try:
        shell = BRepOffsetAPI_MakePipeShell(Wire([edge]).wrapped)
        shell.SetMode(gp_Dir(*part.trajectory.plane.normal))
        shell.SetTransitionMode(BRepBuilderAPI_TransitionMode.BRepBuilderAPI_RoundCorner)
        if law is None:
            shell.Add(section.wrapped, False, False)
        else:
            shell.SetLaw(section.wrapped, law, False, False)
        shell.Build()
        if not shell.IsDone() or not shell.MakeSolid():
            raise SweepError(part.name, f"OpenCascade could not sweep {what or 'the profile along the trajectory'}")
        return Solid(shell.Shape())
    except Standard_Failure as err:
        raise SweepError(part.name, f"OpenCascade failed while sweeping{' ' + what if what else ''} ({err})") from err


def half_sizes(part: Part, factor: float = 1.0) -> tuple[float, float]:
    """The profile's half width and half height (a circle's radius twice), times ``factor``."""
    prof = part.profile
    if isinstance(prof, Circle):
        return prof.radius * factor, prof.radius * factor
    assert isinstance(prof, Rectangle)
    return prof.width * factor / 2, prof.height * factor / 2


def build_part(part: Part) -> Solid:
    """Build one part as a valid closed solid (raises PartGraphError or SweepError)."""
    from build123d import Edge, Solid

    path = sweep_path(part)
    check_sweep_path(part, path)
    edge = Edge(path.edge)
    constant = max(part.scales) - min(part.scales) <= 1e-12 * max(part.scales)
    # Equal scales: sweep the sized profile itself (sized about its own centre, on the
    # path) with no law, so a straight cylinder keeps an analytic cylindrical face that
    # CAD tools recognise.
    profile = section_wire(part, edge, *half_sizes(part, part.scales[0] if constant else 1.0))
    solid = sweep_section(part, edge, profile, None if constant else path.law)
    if _inside_out(solid):
        assert solid.wrapped is not None  # a swept solid is never empty
        solid = Solid(solid.wrapped.Reversed())
    if not solid.is_valid:
        raise SweepError(part.name, "the swept solid is not a valid closed solid")
    return solid


def _inside_out(solid: Solid) -> bool:
    """Whether the solid's faces point inward (a point at infinity classifies as inside).

    Much cheaper than the sign of the volume integral on swept B-spline faces.
    """
    from OCP.BRepClass3d import BRepClass3d_SolidClassifier
    from OCP.TopAbs import TopAbs_IN

    classifier = BRepClass3d_SolidClassifier(solid.wrapped)
    classifier.PerformInfinitePoint(1e-7)
    return classifier.State() == TopAbs_IN


def build_model(graph: PartGraph) -> Model:
    """Build every part of ``graph`` (in graph order)."""
    return Model(graph=graph, parts=tuple(BuiltPart(p, build_part(p)) for p in graph.parts))


def build_what_builds(graph: PartGraph) -> tuple[Model, list[str]]:
    """Build the parts that build; drop each part that does not, with the parts hanging
    from it, and say so (one warning per dropped part).

    For graphs the image side made: a fit that yields an unbuildable part is the fit's
    failure, not the user's input, and loses that part, not the photo. A graph a user
    wrote goes through :func:`build_model`, where the same failure is reported. Raises
    NothingFoundError when no part is left."""

    built: list[BuiltPart] = []
    gone: set[str] = set()
    warnings: list[str] = []
    for p in graph.parts:
        if p.parent in gone:
            gone.add(p.name)
            warnings.append(f"{p.name}: dropped (it hangs from {p.parent}, which was dropped)")
            continue
        try:
            built.append(BuiltPart(p, build_part(p)))
        except (PartGraphError, SweepError) as err:
            gone.add(p.name)
            warnings.append(f"{p.name}: dropped ({err.what})")
    if not built:
        raise NothingFoundError("model", "no part could be built: " + "; ".join(warnings))
    kept = graph.keeping(bp.part.name for bp in built) if gone else graph
    return Model(graph=kept, parts=tuple(built)), warnings
