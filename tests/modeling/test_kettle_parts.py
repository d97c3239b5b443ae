"""A kettle's handle and spout are hung from its body, not stood on an end face as
legs (``attachments.fit_leg``): on generated teapots whose truth is known (the set
``autosweep synth 30 --seed 7700 --families teapot``, used to develop the rules)."""

from __future__ import annotations

from pathlib import Path

import pytest

from autosweep_cad.graph import load_graph
from recognition.masks import read_masks
from recognition.modeling import model_from_masks
from recognition.synth.engine import SynthConfig, write_scene

SET = SynthConfig(count=30, seed=7700, size=256, families=("teapot",))


def _modeled(tmp_path: Path, index: int):
    write_scene(SET, index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    return truth, model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph


@pytest.mark.parametrize(
    "index",
    [
        pytest.param(3, id="handle-in-front"),  # the handle seen within the body's outline
        pytest.param(6, id="spout-from-above"),  # a spout rising near the top face the camera sees
    ],
)
def test_kettle_parts_are_not_legs(tmp_path: Path, index: int) -> None:
    truth, graph = _modeled(tmp_path, index)
    assert not any(p.name.startswith("leg_") for p in truth.parts)
    names = [p.name for p in graph.parts]
    assert not [n for n in names if n.startswith("leg_")], names
    hung = [p for p in graph.parts if p.name.startswith("handle_")]
    assert hung and all(p.parent is not None for p in hung)
