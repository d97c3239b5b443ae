"""autosweep-cad: one photograph of a human-made object in, editable CAD out.

The CAD side: the part graph, the contract both sides share (:mod:`autosweep_cad.graph`);
the solids (:mod:`autosweep_cad.solids`); the files (:mod:`autosweep_cad.files`); scripted
edits (:mod:`autosweep_cad.edit`). On top of both sides: the pipeline
(:mod:`autosweep_cad.pipeline`) and the CLI. The image side lives in the ``recognition``
package and produces part graphs; see ``docs/architecture.md``.

Importing this package is cheap: submodules (and with them numpy and OpenCascade) load
on first use of a name below.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "PartGraph": "graph",
    "Part": "graph",
    "Circle": "graph",
    "Rectangle": "graph",
    "Trajectory": "graph",
    "TrajectoryPlane": "graph",
    "Camera": "graph",
    "PartKind": "graph",
    "CurveKind": "graph",
    "load_graph": "graph",
    "save_graph": "graph",
    "build_model": "solids.build",
    "build_part": "solids.build",
    "Model": "solids.build",
    "write_outputs": "files.export",
    "Format": "files.export",
    "AutosweepError": "errors",
    "BadInputError": "errors",
    "PartGraphError": "errors",
    "SweepError": "errors",
    "ExitCode": "errors",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'autosweep_cad' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
