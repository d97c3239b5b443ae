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
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from . import tolerances as tol
from .errors import PartGraphError, SweepError
from .graph import Circle, CurveKind, Part, PartGraph, Rectangle

if TYPE_CHECKING:  # build123d pulls in OpenCascade: import it only where it is used.
    from build123d import Compound, Edge, Solid

__all__ = [
    "BuiltPart",
    "Model",
    "build_part",
    "build_model",
    "check_sweep",
    "sweep_path",
    "SweepPath",
    "trajectory_edge",
    "scale_law",
    "sample_path",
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
    from build123d import Edge, Vector

    pts = [Vector(*p) for p in part.trajectory.points]
    if part.trajectory.curve is CurveKind.LINE or len(pts) == 2:
        return Edge.make_line(pts[0], pts[-1])
    try:
        return Edge.make_spline(pts)
    except Exception as err:  # OCC raises its own StdFail types
        raise SweepError(f"{part.name}.trajectory", f"no spline through these points ({err})") from err


def scale_law(edge: Edge, scales: tuple[float, ...]):
    """A C2 law of the scale over the edge's parameter, frames uniform in arc length."""
    from OCP.gp import gp_Pnt2d
    from OCP.Law import Law_Interpol
    from OCP.TColgp import TColgp_Array1OfPnt2d

    m = len(scales)
    arr = TColgp_Array1OfPnt2d(1, m)
    for i, s in enumerate(scales):
        arr.SetValue(i + 1, gp_Pnt2d(edge.param_at(i / (m - 1)), s))
    law = Law_Interpol()
    law.Set(arr, False)
    return law


@dataclass(frozen=True)
class PathSamples:
    """A trajectory sampled densely; all arrays have one row per sample.

    ``points`` : (n, 3), ``tangents`` : (n, 3) unit, ``curvature`` : (n,) 1/mm,
    ``arclength`` : (n,) mm from the start, ``params`` : (n,) edge parameters.
    """

    points: np.ndarray
    tangents: np.ndarray
    curvature: np.ndarray
    arclength: np.ndarray
    params: np.ndarray


def sample_path(edge: Edge, n: int = tol.PATH_SAMPLES) -> PathSamples:
    """Sample an edge uniformly in its parameter, with curvature from the derivatives."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.gp import gp_Pnt, gp_Vec

    curve = BRepAdaptor_Curve(edge.wrapped)
    u = np.linspace(curve.FirstParameter(), curve.LastParameter(), n)
    pts, d1s, d2s = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    p, v1, v2 = gp_Pnt(), gp_Vec(), gp_Vec()
    for i, ui in enumerate(u):
        curve.D2(float(ui), p, v1, v2)
        pts[i] = (p.X(), p.Y(), p.Z())
        d1s[i] = (v1.X(), v1.Y(), v1.Z())
        d2s[i] = (v2.X(), v2.Y(), v2.Z())
    speed = np.linalg.norm(d1s, axis=1)
    curvature = np.linalg.norm(np.cross(d1s, d2s), axis=1) / np.maximum(speed, 1e-300) ** 3
    ds = 0.5 * (speed[1:] + speed[:-1]) * np.diff(u)
    arclength = np.concatenate([[0.0], np.cumsum(ds)])
    return PathSamples(pts, d1s / speed[:, None], curvature, arclength, u)


@dataclass(frozen=True)
class SweepPath:
    """A part's evaluated axis: the OCC edge, its scale law, dense samples and the law's
    value at each sample (``scale`` : (n,))."""

    edge: Edge
    law: object
    samples: PathSamples
    scale: np.ndarray


@lru_cache(maxsize=256)
def sweep_path(part: Part) -> SweepPath:
    """Evaluate a part's axis once; the checks, the builder and the mesher share it."""
    edge = trajectory_edge(part)
    law = scale_law(edge, part.scales)
    samples = sample_path(edge)
    scale = np.array([law.Value(float(u)) for u in samples.params])
    return SweepPath(edge, law, samples, scale)


def _check_sweep(part: Part, path: SweepPath) -> None:
    """Refuse a sweep whose surface would fold onto itself (bad input, exit 2)."""
    s, scale = path.samples, path.scale
    smax = max(part.scales)
    low = np.flatnonzero(scale <= tol.MIN_SCALE_FRACTION * smax)
    if low.size:
        at = s.arclength[low[0]] / s.arclength[-1]
        raise PartGraphError(
            f"{part.name}.scales",
            f"the smooth scale law through these frames falls to {scale[low[0]]:.3g} near {at:.0%} of the length "
            "(scales change too abruptly between frames)",
        )
    extent = part.profile.half_extent_in_plane() * scale
    fold = s.curvature * extent
    worst = int(np.argmax(fold))
    if fold[worst] >= tol.MAX_CURVATURE_EXTENT:
        at = s.arclength[worst] / s.arclength[-1]
        raise PartGraphError(
            f"{part.name}.trajectory",
            f"bends to a radius of {1 / s.curvature[worst]:.3g} mm near {at:.0%} of its length, tighter than the "
            f"profile's half-size {extent[worst]:.3g} mm there: the sweep would self-intersect",
        )
    # The path must not come back into its own tube: samples far apart along the path
    # must stay farther apart in space than their two half-sizes.
    from scipy.spatial import cKDTree

    pairs = cKDTree(s.points).query_pairs(2.0 * float(extent.max()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(s.points[i] - s.points[j], axis=1)
        reach = extent[i] + extent[j]
        clash = np.flatnonzero((np.abs(s.arclength[i] - s.arclength[j]) > 2.0 * reach) & (d < reach))
        if clash.size:
            k = clash[np.argmin(d[clash])]
            total = s.arclength[-1]
            raise PartGraphError(
                f"{part.name}.trajectory",
                f"passes within {d[k]:.3g} mm of itself (at {s.arclength[min(i[k], j[k])] / total:.0%} and "
                f"{s.arclength[max(i[k], j[k])] / total:.0%} of its length) with a profile {reach[k] / 2:.3g} mm "
                "in half-size: the sweep would self-intersect",
            )


def check_sweep(part: Part) -> None:
    """Raise PartGraphError if the part's sweep would self-intersect (no solid is built)."""
    _check_sweep(part, sweep_path(part))


def _profile_wire(part: Part, edge: Edge, factor: float = 1.0):
    """The profile, sized by ``factor``, at the start of the path, perpendicular to its tangent."""
    from build123d import Plane, Vector, Wire

    t0 = edge.tangent_at(0)
    binormal = Vector(*part.trajectory.plane.normal)
    in_plane = binormal.cross(t0)
    if in_plane.length < 1e-9:
        raise PartGraphError(f"{part.name}.trajectory.plane.normal", "is parallel to the trajectory")
    prof = part.profile
    if isinstance(prof, Circle):
        return Wire.make_circle(prof.radius * factor, Plane(origin=edge.position_at(0), x_dir=in_plane, z_dir=t0))
    assert isinstance(prof, Rectangle)
    a = math.radians(prof.angle_deg)
    x_dir = in_plane.normalized() * math.cos(a) + binormal.normalized() * math.sin(a)
    return Wire.make_rect(prof.width * factor, prof.height * factor, Plane(origin=edge.position_at(0), x_dir=x_dir, z_dir=t0))


def build_part(part: Part) -> Solid:
    """Build one part as a valid closed solid (raises PartGraphError or SweepError)."""
    from build123d import Solid, Wire
    from OCP.BRepBuilderAPI import BRepBuilderAPI_TransitionMode
    from OCP.BRepOffsetAPI import BRepOffsetAPI_MakePipeShell
    from OCP.gp import gp_Dir
    from OCP.Standard import Standard_Failure

    path = sweep_path(part)
    _check_sweep(part, path)
    edge, law = path.edge, path.law
    constant = max(part.scales) - min(part.scales) <= 1e-12 * max(part.scales)
    # Equal scales: sweep the sized profile itself (sized about its own centre, on the path).
    profile = _profile_wire(part, edge, part.scales[0] if constant else 1.0)
    try:
        shell = BRepOffsetAPI_MakePipeShell(Wire([edge]).wrapped)
        shell.SetMode(gp_Dir(*part.trajectory.plane.normal))
        shell.SetTransitionMode(BRepBuilderAPI_TransitionMode.BRepBuilderAPI_RoundCorner)
        if constant:
            # No law, so a straight cylinder keeps an analytic cylindrical face that CAD
            # tools recognise.
            shell.Add(profile.wrapped, False, False)
        else:
            shell.SetLaw(profile.wrapped, law, False, False)
        shell.Build()
        if not shell.IsDone() or not shell.MakeSolid():
            raise SweepError(part.name, "OpenCascade could not sweep the profile along the trajectory")
        solid = Solid(shell.Shape())
    except Standard_Failure as err:
        raise SweepError(part.name, f"OpenCascade failed while sweeping ({err})") from err
    if _inside_out(solid):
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
