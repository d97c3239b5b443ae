"""The part graph: the contract between the image side and the CAD side.

:mod:`.model` holds the graph's data and the rules a schema states (loaded and saved as
JSON, validated once at the boundary); :mod:`.camera` the camera that saw it;
:mod:`.axis` a part's axis as the kernel sweeps it and the rules a sweep must keep;
:mod:`.tube` a part's surface as a triangle mesh; :mod:`.transform` moves parts;
:mod:`.relations` the rules a graph's relations keep (coaxial, parallel, same floor). Both
sides import this package; it imports neither.
"""

from autosweep_cad.graph.camera import Camera, Intrinsics, Vec3
from autosweep_cad.graph.model import (
    SCHEMA_ID,
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Profile,
    Rectangle,
    Relation,
    RelationKind,
    Trajectory,
    TrajectoryPlane,
    graph_schema,
    load_graph,
    save_graph,
)

__all__ = [
    "SCHEMA_ID",
    "Camera",
    "Circle",
    "CurveKind",
    "Intrinsics",
    "Part",
    "PartGraph",
    "PartKind",
    "Profile",
    "Rectangle",
    "Relation",
    "RelationKind",
    "Trajectory",
    "TrajectoryPlane",
    "Vec3",
    "graph_schema",
    "load_graph",
    "save_graph",
]
