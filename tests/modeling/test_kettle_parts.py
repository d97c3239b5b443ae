"""A kettle's handle and spout are hung from its body, not stood on an end face as
legs (``attachments.fit_leg``), and its knob carries the body's axis on: on generated
teapots whose truth is known (the set ``autosweep synth 30 --seed 7700 --families
teapot``, used to develop the rules)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.graph import load_graph
from recognition.masks import read_masks
from recognition.modeling import model_from_masks
from recognition.modeling.stage import fit_parts
from recognition.synth.engine import SynthConfig, write_scene
from tests.helpers import angle_deg, camera_normal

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


def test_a_squat_knob_seen_without_its_top_carries_the_bodys_axis_on(tmp_path: Path) -> None:
    # Its mask is wider than tall, so its longer side runs across the body's axis; lifted
    # as a handle it came out a curved tube longer than the body (404 mm against 249).
    # Centred on the body's image axis, it is carried on along it as a stem is.
    write_scene(SET, 20, tmp_path)
    d = tmp_path / "scene_000020"
    truth = load_graph(d / "parts.json")
    fit = fit_parts(read_masks(d / "masks"), focal_px=truth.camera.fx)
    (knob,) = [f for f in fit.fitted if f.body.name == "cylinder_body_2"]
    parent = {f.body.name: f for f in fit.fitted}[knob.parent]
    assert knob.profile is None and knob.straight

    def axis(f):
        c = f.swept.centres
        return c[-1] - c[0]

    a, b = axis(knob), axis(parent)
    assert angle_deg(a, b) <= 2.0
    assert np.linalg.norm(a) <= 0.25 * np.linalg.norm(b)


@pytest.mark.parametrize("index", [11, 12])
def test_a_spout_seen_with_its_opening_hangs_from_its_body_in_its_true_plane(tmp_path: Path, index: int) -> None:
    # Swept from its opening alone, these spouts' planes were 43 and 65 degrees off and
    # they stood apart from the body; hung from it, in the plane whose lift ends along
    # the opening's normal, both are within a few degrees.
    write_scene(SET, index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    meta = json.loads((d / "scene.json").read_text())
    truth_of = {Path(i["file"]).stem: i["part"] for i in meta["instances"] if i.get("file")}
    res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx)
    (spout,) = [p for p in res.graph.parts if [truth_of[m] for m in res.sources[p.name]] == ["spout_0"] * 2]
    assert spout.parent is not None
    assert angle_deg(camera_normal(res.graph, spout), camera_normal(truth, truth.part("spout_0"))) <= 8.0
