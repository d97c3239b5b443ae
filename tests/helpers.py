"""Shared test helpers: sample paths, part factories, independent file readers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from autosweep_cad.graph import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = sorted((ROOT / "samples").glob("*.json"))
XZ = TrajectoryPlane(origin=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))


def filled_polygon(polygon: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A polygon's image points (n, 2) filled into a boolean mask of ``shape``, at
    sixteenth-pixel precision (how the focal tests rasterize a profile's outline)."""
    import cv2

    out = np.zeros(shape, np.uint8)
    cv2.fillPoly(out, [np.round(polygon * 16).astype(np.int32)], 1, shift=4)
    return out.astype(bool)


def cylinder(
    name="body_0", radius=10.0, points=((0, 0, 0), (0, 0, 100)), scales=(1.0, 1.0), curve=CurveKind.LINE, plane=XZ, **kw
) -> Part:
    return Part(
        name=name,
        kind=PartKind.CYLINDER,
        profile=Circle(float(radius)),
        trajectory=Trajectory(curve, plane, tuple(tuple(float(c) for c in p) for p in points)),
        scales=tuple(float(s) for s in scales),
        **kw,
    )


def cuboid(
    name="box_0",
    width=20.0,
    height=10.0,
    points=((0, 0, 0), (0, 0, 50)),
    scales=(1.0, 1.0),
    curve=CurveKind.LINE,
    angle_deg=0.0,
    plane=XZ,
    **kw,
) -> Part:
    return Part(
        name=name,
        kind=PartKind.CUBOID,
        profile=Rectangle(float(width), float(height), float(angle_deg)),
        trajectory=Trajectory(curve, plane, tuple(tuple(float(c) for c in p) for p in points)),
        scales=tuple(float(s) for s in scales),
        **kw,
    )


def graph(*parts: Part, name="model") -> PartGraph:
    return PartGraph(parts=tuple(parts), name=name).validated()


def arc_points(radius: float, degrees: float, n: int = 9):
    """Points on an arc in the XZ plane, starting at the origin heading +Z."""
    out = []
    for i in range(n):
        a = math.radians(degrees) * i / (n - 1)
        out.append((radius * (1 - math.cos(a)), 0.0, radius * math.sin(a)))
    return out


def read_step_parts(path: Path) -> dict[str, object]:
    """Read a STEP file through OCP's XDE reader: {label name: TopoDS_Shape} of leaf solids."""
    from OCP.STEPCAFControl import STEPCAFControl_Reader
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDataStd import TDataStd_Name
    from OCP.TDF import TDF_Label, TDF_LabelSequence
    from OCP.TDocStd import TDocStd_Document
    from OCP.XCAFDoc import XCAFDoc_DocumentTool

    doc = TDocStd_Document(TCollection_ExtendedString("doc"))
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    reader.SetColorMode(True)
    assert reader.ReadFile(str(path)) == 1, "STEP file did not parse"
    assert reader.Transfer(doc)
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    found: dict[str, object] = {}

    def name_of(label):
        attr = TDataStd_Name()
        return attr.Get().ToExtString() if label.FindAttribute(TDataStd_Name.GetID_s(), attr) else None

    def walk(label):
        if tool.IsAssembly_s(label):
            comps = TDF_LabelSequence()
            tool.GetComponents_s(label, comps)
            for i in range(1, comps.Length() + 1):
                walk(comps.Value(i))
        elif tool.IsReference_s(label):
            ref = TDF_Label()
            tool.GetReferredShape_s(label, ref)
            walk(ref)
        else:
            found[name_of(label)] = tool.GetShape_s(label)

    roots = TDF_LabelSequence()
    tool.GetFreeShapes(roots)
    for i in range(1, roots.Length() + 1):
        walk(roots.Value(i))
    return found


def styled_scene(tmp_path: Path, *, style: str, family: str, size: int = 256) -> Path:
    """The first scene of a fixed seed whose style is ``style`` (deterministic)."""
    from recognition.synth.engine import SynthConfig, scene_seed, write_scene
    from recognition.synth.scene import make_scene

    for index in range(200):
        cfg = SynthConfig(count=1, seed=4242, size=size, families=(family,), clutter=False)
        if make_scene(scene_seed(cfg.seed, index), size, cfg.families, clutter=False).style == style:
            write_scene(cfg, index, tmp_path)
            return tmp_path / f"scene_{index:06d}"
    raise AssertionError(f"no {style} scene in 200 seeds")


def bench_module(name: str):
    """A benchmark script of ``bench/`` as a module (its measures shared with the tests)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def camera_normal(graph: PartGraph, part: Part) -> np.ndarray:
    """A part's trajectory-plane normal in the camera frame of ``graph``'s photo."""
    assert graph.camera is not None
    return np.asarray(graph.camera.world_from_camera)[:3, :3].T @ np.asarray(part.trajectory.plane.normal)


def angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    """The angle (degrees, 0-90) between two lines or plane normals, whichever way each points."""
    cos = abs(float(u @ v)) / float(np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(min(1.0, cos)))
