"""A part's axis as the kernel sweeps it, and the rules every sweep must keep.

The rules a JSON schema cannot state about a sweep (a bend tighter than the profile, a
path that runs back into its own tube, a scale law that collapses between frames) need
the evaluated curve. They are judged here, on the very curve the kernel sweeps: the line
or interpolating B-spline that OpenCascade builds through the trajectory points, and the
C2 scale law over its parameter. A re-implementation of OpenCascade's interpolation in
numpy would drift from the solid by a little, and a rule checked on another curve than
the one built is a rule not checked.

So this one module of the contract evaluates curves with OpenCascade's geometry
(``GeomAPI``, ``Law``, ``BRepAdaptor``, imported on first use); it builds no faces or
solids. The modeling stage, the synthetic engine and the editor check sweeps here
without importing the CAD kernel; :mod:`autosweep_cad.solids.build` sweeps along the
same :class:`SweepPath`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from autosweep_cad import tolerances as tol
from autosweep_cad.errors import PartGraphError, SweepError
from autosweep_cad.graph.model import CurveKind, Part

__all__ = [
    "PathSamples",
    "SweepPath",
    "axis_edge",
    "check_sweep",
    "check_sweep_path",
    "sample_path",
    "scale_law",
    "sweep_path",
]

#: Point spacing below which OpenCascade refuses to interpolate (its default).
SPLINE_TOLERANCE = 1e-6


def axis_edge(part: Part) -> Any:
    """The part's axis as one OpenCascade edge (``TopoDS_Edge``): a line, or the
    interpolating B-spline through the trajectory points."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge
    from OCP.GeomAPI import GeomAPI_Interpolate
    from OCP.gp import gp_Pnt
    from OCP.TColgp import TColgp_HArray1OfPnt

    pts = [gp_Pnt(*(float(c) for c in p)) for p in part.trajectory.points]
    if part.trajectory.curve is CurveKind.LINE or len(pts) == 2:
        line = BRepBuilderAPI_MakeEdge(pts[0], pts[-1])
        if not line.IsDone():
            raise SweepError(f"{part.name}.trajectory", "no line between its end points (they are too close)")
        return line.Edge()
    try:
        arr = TColgp_HArray1OfPnt(1, len(pts))
        for i, p in enumerate(pts):
            arr.SetValue(i + 1, p)
        spline = GeomAPI_Interpolate(arr, False, SPLINE_TOLERANCE)
        spline.Perform()
        if not spline.IsDone():
            raise ValueError("B-spline interpolation failed")
        return BRepBuilderAPI_MakeEdge(spline.Curve()).Edge()
    except Exception as err:  # OCC raises its own StdFail types
        raise SweepError(f"{part.name}.trajectory", f"no spline through these points ({err})") from err


def _param_at(edge: Any, fraction: float) -> float:
    """The edge's parameter at ``fraction`` of its arc length."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GCPnts import GCPnts_AbscissaPoint

    curve = BRepAdaptor_Curve(edge)
    length = GCPnts_AbscissaPoint.Length_s(curve)
    return GCPnts_AbscissaPoint(curve, length * fraction, curve.FirstParameter()).Parameter()


def scale_law(edge: Any, scales: Sequence[float] | np.ndarray, at: Sequence[float] | np.ndarray | None = None) -> Any:
    """A C2 law of the scale over the edge's parameter: ``scales[i]`` at arc-length
    fraction ``at[i]`` (frames uniform in arc length when ``at`` is not given)."""
    from OCP.gp import gp_Pnt2d
    from OCP.Law import Law_Interpol
    from OCP.TColgp import TColgp_Array1OfPnt2d

    m = len(scales)
    arr = TColgp_Array1OfPnt2d(1, m)
    for i, s in enumerate(scales):
        arr.SetValue(i + 1, gp_Pnt2d(_param_at(edge, i / (m - 1) if at is None else float(at[i])), float(s)))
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


def sample_path(edge: Any, n: int = tol.PATH_SAMPLES) -> PathSamples:
    """Sample an edge uniformly in its parameter, with curvature from the derivatives."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.gp import gp_Pnt, gp_Vec

    curve = BRepAdaptor_Curve(edge)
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
    """A part's evaluated axis: the OpenCascade edge, its scale law, dense samples and
    the law's value at each sample (``scale`` : (n,))."""

    edge: Any
    law: Any
    samples: PathSamples
    scale: np.ndarray


@lru_cache(maxsize=256)
def sweep_path(part: Part) -> SweepPath:
    """Evaluate a part's axis once; the checks, the builder and the mesher share it."""
    edge = axis_edge(part)
    law = scale_law(edge, part.scales)
    samples = sample_path(edge)
    scale = np.array([law.Value(float(u)) for u in samples.params])
    return SweepPath(edge, law, samples, scale)


def check_sweep_path(part: Part, path: SweepPath) -> None:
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
    _check_no_return(part, s, extent)


def _check_no_return(part: Part, s: PathSamples, extent: np.ndarray) -> None:
    """The path must not come back into its own tube: samples far apart along the path
    must stay farther apart in space than their two half-sizes."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(s.points).query_pairs(2.0 * float(extent.max()), output_type="ndarray")
    if not len(pairs):
        return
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
    check_sweep_path(part, sweep_path(part))
