"""A fitted part in the camera frame (its profile, swept axis and parent), and how well
the silhouette of a set of them explains the masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import (
    PartKind,
)
from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.graph.tube import tube_faces
from recognition.masks import Instance
from recognition.metrics import mask_iou
from recognition.modeling.profile_fit import (
    Circle3D,
    Rect3D,
)
from recognition.modeling.sweep import SweptAxis, section_points

#: What fitting one part may raise on masks it cannot model: its own BadInputError (a
#: degenerate ellipse or quadrilateral), and numpy's and scipy's errors on degenerate
#: geometry (a singular system, residuals that are not finite). One part's failure costs
#: that part, with a warning that names it, not the photo.
FIT_FAILURES = (BadInputError, ValueError, ArithmeticError, IndexError)


@dataclass
class Fitted:
    body: Instance
    kind: PartKind
    swept: SweptAxis
    ref: np.ndarray  # section orientation reference (plane normal of the trajectory)
    straight: bool
    profile: Circle3D | Rect3D | None
    parent: str | None = None
    #: The name of the profile mask the part was fitted from (None: profile-less).
    profile_mask: str | None = None


def silhouette_iou(fitted: list[Fitted], k: Intrinsics, target: np.ndarray) -> float:
    from recognition.raster import rasterize

    verts, faces, off = [], [], 0
    for f in fitted:
        v, fc = tube_mesh(f)
        verts.append(v)
        faces.append(fc + off)
        off += len(v)
    h, w = target.shape
    r = rasterize(np.concatenate(verts), np.concatenate(faces), Intrinsics(w, h, k.f, k.f, k.cx, k.cy))
    return mask_iou(r.hit, target)


def tube_mesh(f: Fitted, m: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A quick closed mesh of a fitted sweep in the camera frame (for scoring)."""
    half = None
    if isinstance(f.profile, Rect3D):
        half = (f.profile.height / 2, f.profile.width / 2)  # along (ref, tangent x ref)
    rings = [
        c + s * (section_points(c, t, f.ref, half, m) - c)
        for c, t, s in zip(f.swept.centres, f.swept.tangents, f.swept.sizes)
    ]
    v = np.concatenate(rings + [f.swept.centres[[0, -1]]])
    faces = tube_faces(len(rings), len(rings[0]))
    # Both windings: the scorer culls back faces and this mesh's orientation varies.
    return v, np.concatenate([faces, faces[:, ::-1]])
