"""How far to trust a recognized model: a confidence per part and one for the model.

Each is a logistic model of measured evidence, calibrated on held-out synthetic scenes
(``python bench/calibrate_confidence.py``; never on the real photos) and shipped in
``confidence.json`` beside this module with its provenance:

* a part: the segmenter's scores of the masks it was modeled from (its body's, its
  profile's; 1 for masks a user gave), how well the part's own silhouette through the
  recovered camera explains those masks (IoU), and whether a profile was seen;
* the model: its parts' confidences weighted by mask area, the smallest of them, and
  how well the whole model's silhouette explains the union of the masks.

A part is "good" in calibration when its silhouette matches the true part it covers
with IoU >= 0.7; a model when its silhouette matches the true object with IoU >= 0.8.
The confidences are those probabilities, on scenes like the training scenes: on real
photos they rank models better than they measure them (see the README's table).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from autosweep_cad.graph import PartGraph
from recognition.masks import MaskSet
from recognition.metrics import mask_iou

__all__ = ["LOW_CONFIDENCE", "Confidence", "confidence", "model_features", "part_features"]

#: Below this model confidence the run warns that the model may not match the photo.
LOW_CONFIDENCE = 0.5
PART_FEATURES = ("body_score", "profile_score", "silhouette_iou", "has_profile")
MODEL_FEATURES = ("part_mean", "part_min", "silhouette_iou")


@dataclass(frozen=True)
class Confidence:
    """``model`` in 0..1 and ``parts[name]`` in 0..1."""

    model: float
    parts: dict[str, float]

    def to_dict(self) -> dict:
        return {"model": round(self.model, 4), "parts": {k: round(v, 4) for k, v in self.parts.items()}}


@lru_cache(maxsize=1)
def _calibration() -> dict:
    return json.loads(resources.files("autosweep_cad.pipeline").joinpath("confidence.json").read_text())


def _logistic(weights: Mapping[str, float], features: Mapping[str, float]) -> float:
    z = weights["bias"] + sum(weights[k] * float(features[k]) for k in features)
    # Clamped so that no confidence is exactly 0 or 1: --min-confidence 1 keeps nothing.
    return 1.0 / (1.0 + math.exp(-max(-30.0, min(30.0, z))))


def part_features(
    graph: PartGraph,
    masks: MaskSet,
    sources: Mapping[str, tuple[str, ...]],
    scores: Mapping[str, float] | None,
    silhouettes: Mapping[str, np.ndarray],
) -> dict[str, dict[str, float]]:
    """Part name -> its evidence (:data:`PART_FEATURES`). ``scores``: the segmenter's
    per-mask confidence (None: the masks were given, and count as certain);
    ``silhouettes``: :func:`~autosweep_cad.pipeline.preview.part_silhouettes` of the graph."""
    by_name = {i.name: i for i in masks.instances}

    def score(name: str) -> float:
        return 1.0 if scores is None else float(scores.get(name, 0.0))

    out = {}
    for part in graph.parts:
        names = sources.get(part.name, ())
        used = [by_name[n] for n in names if n in by_name]
        if not used:
            continue
        target = np.logical_or.reduce([i.mask for i in used])
        out[part.name] = {
            "body_score": score(names[0]),
            "profile_score": score(names[1]) if len(names) > 1 else 0.0,
            "silhouette_iou": mask_iou(silhouettes[part.name], target),
            "has_profile": 1.0 if len(names) > 1 else 0.0,
        }
    return out


def model_features(
    masks: MaskSet,
    parts: Mapping[str, float],
    sources: Mapping[str, tuple[str, ...]],
    silhouettes: Mapping[str, np.ndarray],
) -> dict[str, float]:
    """The model's evidence (:data:`MODEL_FEATURES`) from its parts' confidences; the
    model's silhouette is the union of its parts' (one rasterization serves both)."""
    by_name = {i.name: i for i in masks.instances}
    weight = {p: sum(by_name[n].area for n in sources.get(p, ()) if n in by_name) for p in parts}
    total = sum(weight.values()) or 1.0
    return {
        "part_mean": sum(parts[p] * weight[p] for p in parts) / total if parts else 0.0,
        "part_min": min(parts.values()) if parts else 0.0,
        "silhouette_iou": mask_iou(np.logical_or.reduce(list(silhouettes.values())), masks.union()),
    }


def confidence(
    graph: PartGraph,
    masks: MaskSet,
    sources: Mapping[str, tuple[str, ...]],
    scores: Mapping[str, float] | None,
    *,
    seen: np.ndarray | None = None,
) -> Confidence:
    """The calibrated confidences of a recognized model (its graph must have a camera).
    ``seen``: :func:`~autosweep_cad.pipeline.preview.parts_seen` of the graph, when known."""
    from autosweep_cad.pipeline.preview import part_silhouettes

    cal = _calibration()
    silhouettes = part_silhouettes(graph, seen=seen)
    feats = part_features(graph, masks, sources, scores, silhouettes)
    parts = {name: _logistic(cal["part"]["weights"], f) for name, f in feats.items()}
    model = _logistic(cal["model"]["weights"], model_features(masks, parts, sources, silhouettes))
    return Confidence(model, parts)
