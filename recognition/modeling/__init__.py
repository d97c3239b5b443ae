"""The modeling stage (paper §5): part masks -> fitted parts -> a part graph."""

from recognition.modeling.options import ModelingOptions
from recognition.modeling.stage import (
    DEFAULT_SIZE_MM,
    FOV_RANGE_DEG,
    FittedParts,
    ModelingResult,
    fit_parts,
    graph_from_fit,
    model_from_masks,
)

__all__ = [
    "DEFAULT_SIZE_MM",
    "FOV_RANGE_DEG",
    "FittedParts",
    "ModelingOptions",
    "ModelingResult",
    "fit_parts",
    "graph_from_fit",
    "model_from_masks",
]
