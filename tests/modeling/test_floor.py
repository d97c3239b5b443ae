"""Legs made parallel and stood on one floor (recognition.modeling.relations.legs_relations):
on constructed fits whose truth is known, and on generated tables, whose legs are
parallel and stand on one floor in truth; the relations they leave in the graph hold
there and are kept by edits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.errors import PartGraphError
from autosweep_cad.graph import PartKind, RelationKind
from recognition.masks import Instance, MaskClass
from recognition.modeling.fitted import Fitted
from recognition.modeling.relations import FLOOR_SHARE, PARALLEL_DEG, legs_relations
from recognition.modeling.sweep import SweptAxis
from tests.helpers import angle_deg

#: How close a fit's directions and feet must come after the adjustment: float noise.
EXACT = 1e-9


def _part(number: int, start, end, *, parent: str | None = None, radius: float = 0.02) -> Fitted:
    """A straight fitted cylinder from ``start`` to ``end`` (camera frame), 6 frames."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    t = np.linspace(0.0, 1.0, 6)[:, None]
    d = (end - start) / np.linalg.norm(end - start)
    ref = np.cross(d, [1.0, 0.0, 0.0])
    body = Instance(MaskClass.CYLINDER_BODY, number, np.zeros((4, 4), bool), f"b{number}.png")
    swept = SweptAxis(start + t * (end - start), np.repeat(d[None], 6, axis=0), np.full(6, radius))
    return Fitted(body, PartKind.CYLINDER, swept, ref / np.linalg.norm(ref), True, None, parent=parent)


def _tilted(down: np.ndarray, degrees: float, about: np.ndarray) -> np.ndarray:
    """``down`` turned by ``degrees`` about ``about`` (Rodrigues)."""
    k = about / np.linalg.norm(about)
    a = math.radians(degrees)
    return down * math.cos(a) + np.cross(k, down) * math.sin(a) + k * (k @ down) * (1 - math.cos(a))


def _table(tilts=(3.0, -2.0, 1.0, -1.5), lengths=(1.0, 0.99, 1.01, 1.0)) -> dict[str, Fitted]:
    """A top (its axis along the camera's y, seen from above and in front) and four legs
    hanging from its corners, each tilted by a known angle off the top's axis and a known
    share longer or shorter: truth is parallel legs ending on one floor."""
    down = np.array([0.0, 1.0, 0.0])
    fitted = {"cylinder_body_0": _part(0, (0.0, 0.0, 5.0), (0.0, 0.05, 5.0), radius=0.6)}
    corners = [(-0.4, -0.3), (0.4, -0.3), (0.4, 0.3), (-0.4, 0.3)]
    for i, ((x, z), tilt, share) in enumerate(zip(corners, tilts, lengths)):
        top = np.array([x, 0.05, 5.0 + z])
        d = _tilted(down, tilt, np.array([1.0, 0.0, 1.0]) if i % 2 else np.array([0.0, 0.0, 1.0]))
        fitted[f"cylinder_body_{i + 1}"] = _part(i + 1, top, top + 0.7 * share * d, parent="cylinder_body_0")
    return fitted


def _direction(f: Fitted) -> np.ndarray:
    c = f.swept.centres
    return (c[-1] - c[0]) / np.linalg.norm(c[-1] - c[0])


def test_nearly_parallel_legs_are_made_parallel_and_stood_on_one_floor():
    fitted = _table()
    before = {n: f.swept.centres.copy() for n, f in fitted.items()}
    (legs,) = legs_relations(fitted, [])
    names = [f"cylinder_body_{i}" for i in range(1, 5)]
    assert legs.parallel == legs.floor == tuple(names)
    for n in names:
        assert np.abs(_direction(fitted[n]) - legs.down).max() < EXACT, n
        # Each leg turns about its midpoint: its top slides along the parent's face (across
        # ``down``, by at most half the leg's length times the turn), and stays on it.
        moved = fitted[n].swept.centres[0] - before[n][0]
        d0 = (before[n][-1] - before[n][0]) / np.linalg.norm(before[n][-1] - before[n][0])
        turn = math.acos(min(1.0, float(d0 @ legs.down)))
        half = 0.5 * np.linalg.norm(before[n][-1] - before[n][0])
        assert np.linalg.norm(moved) <= half * turn * (1 + 1e-6), n
        assert abs(float(moved @ legs.down)) < half * turn**2, n
    feet = [float(fitted[n].swept.centres[-1] @ legs.down) for n in names]
    assert max(feet) - min(feet) < EXACT
    # The least-squares floor: the mean of the feet along the common direction, and that
    # direction the length-weighted mean of the legs', within a degree of the true one.
    assert feet[0] == pytest.approx(np.mean([before[n][-1] @ legs.down for n in names]), abs=2e-3)
    assert math.degrees(math.acos(legs.down @ [0.0, 1.0, 0.0])) < 1.0
    assert np.array_equal(fitted["cylinder_body_0"].swept.centres, before["cylinder_body_0"])


def test_a_splayed_leg_or_a_short_one_is_left_out():
    # One leg 2 * PARALLEL_DEG off the others is not theirs to make parallel; one whose
    # foot ends 4 * FLOOR_SHARE of its length short is parallel but not on the floor.
    fitted = _table(tilts=(0.5, 2 * PARALLEL_DEG, -0.5, 0.0), lengths=(1.0, 1.0, 1.0, 1.0 - 4 * FLOOR_SHARE))
    splayed = fitted["cylinder_body_2"].swept.centres.copy()
    (legs,) = legs_relations(fitted, [])
    assert legs.parallel == ("cylinder_body_1", "cylinder_body_3", "cylinder_body_4")
    assert legs.floor == ("cylinder_body_1", "cylinder_body_3")
    assert np.array_equal(fitted["cylinder_body_2"].swept.centres, splayed)


def test_a_single_leg_or_a_stacked_stem_makes_no_relation():
    fitted = _table()
    for n in ("cylinder_body_2", "cylinder_body_3", "cylinder_body_4"):
        del fitted[n]
    assert legs_relations(fitted, []) == []
    fitted = _table()
    assert legs_relations(fitted, [["cylinder_body_0", "cylinder_body_1", "cylinder_body_2", "cylinder_body_3"]]) == []


# --------------------------------------------------------------------- generated tables


def _fit_table(tmp_path: Path, seed: int, **options):
    """A generated table's true graph and the graph modeled from its masks (focal given)."""
    from autosweep_cad.graph import load_graph
    from recognition.masks import read_masks
    from recognition.modeling.options import ModelingOptions
    from recognition.modeling.stage import model_from_masks
    from recognition.synth.engine import SynthConfig, write_scene

    d = tmp_path / "scene_000000"
    if not d.is_dir():
        write_scene(SynthConfig(count=1, seed=seed, size=256, families=("table",), clutter=False), 0, tmp_path)
    truth = load_graph(d / "parts.json")
    res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx, options=ModelingOptions(**options))
    return truth, res.graph


def _camera_directions(graph) -> dict[str, np.ndarray]:
    from autosweep_cad.graph.camera import world_to_camera

    out = {}
    for p in graph.parts:
        q = world_to_camera(np.array(p.trajectory.points)[[0, -1]], graph.camera.world_from_camera)
        out[p.name] = (q[1] - q[0]) / np.linalg.norm(q[1] - q[0])
    return out


@pytest.mark.parametrize("seed", [0, 3])
def test_a_tables_legs_are_recorded_parallel_on_one_floor(tmp_path, seed):
    # The generated table's four legs are parallel and stand on one floor in truth. Each
    # fitted on its own, they come out up to 3 degrees apart (seeds 0 and 3); adjusted,
    # they are parallel, their feet at one height (the world's up is the floor's normal),
    # and no leg is farther from the true direction than the worst was before.
    truth, graph = _fit_table(tmp_path, seed)
    _, loose = _fit_table(tmp_path, seed, leg_relations=False)
    legs = tuple(p.name for p in graph.parts if p.name.startswith("leg_"))
    assert len(legs) == 4
    assert [(r.kind, r.parts) for r in graph.relations] == [
        (RelationKind.PARALLEL, legs),
        (RelationKind.SAME_FLOOR, legs),
    ]
    size = max(float(np.ptp(np.array([q for p in graph.parts for q in p.trajectory.points]), axis=0).max()), 1.0)
    feet = [min(q[2] for q in graph.part(n).trajectory.points) for n in legs]
    assert max(feet) - min(feet) < 1e-9 * size
    true_dir = _camera_directions(truth)["leg_0"]

    def worst(g) -> float:
        dirs = _camera_directions(g)
        return max(math.degrees(math.acos(min(1.0, abs(float(dirs[n] @ true_dir))))) for n in legs)

    assert loose.relations == ()
    assert worst(loose) > 1.0 and worst(graph) < worst(loose)


def test_an_edit_keeps_a_fitted_tables_legs_on_their_floor(tmp_path):
    from autosweep_cad import edit as E

    _, graph = _fit_table(tmp_path, 0)
    across = E.move(graph, "leg_1", (5.0, -3.0, 0.0))
    assert across.relations == graph.relations
    with pytest.raises(
        PartGraphError, match=r"move leg_1 takes 'leg_1' off the floor it shares with 'leg_0'.*same_floor"
    ):
        E.move(graph, "leg_1", (0.0, 0.0, 4.0))
    # A fitted leg runs from the top down to its foot, so lengthening it about its first
    # point pushes its foot through the floor: refused, naming the relation.
    with pytest.raises(PartGraphError, match=r"scale leg_2 takes 'leg_2' off the floor.*same_floor"):
        E.set_length(graph, "leg_2", 1.2 * E.arc_length(graph.part("leg_2")))
    with pytest.raises(PartGraphError, match=r"turns 'leg_3' out of parallel with 'leg_0'"):
        E.rotate(graph, "leg_3", "x", 5.0)
    # The top carries every leg: moving it keeps them parallel on one (raised) floor.
    raised = E.move(graph, "box_0", (0.0, 0.0, 10.0))
    assert raised.relations == graph.relations


def test_a_fitted_tables_script_shows_the_floor_and_builds(tmp_path):
    # A fitted leg runs down from the top, so its start's height is the floor less its
    # length along Z: the script derives it, and rebuilds the same solids.
    pytest.importorskip("build123d")
    from autosweep_cad.files.scripts import write_scripts
    from autosweep_cad.solids.build import build_model
    from tests.files.test_scripts import VOLUME_REL, run_script, step_volumes

    _, graph = _fit_table(tmp_path, 3)
    (tmp_path / "out").mkdir()
    write_scripts(graph, tmp_path / "out")
    text = (tmp_path / "out" / "model_build123d.py").read_text()
    assert "# Same floor: leg_0, leg_1, leg_2, leg_3 stand on z = FLOOR_0" in text
    assert 'LEG_1["direction"] = tuple(c for c in LEG_0["direction"])' in text
    run_script(tmp_path / "out", "model_build123d.py", "out.step")
    got = step_volumes(tmp_path / "out" / "out.step")
    want = {bp.name: bp.solid.volume for bp in build_model(graph).parts}
    assert sorted(got) == sorted(want)
    for name, v in want.items():
        assert got[name] == pytest.approx(v, rel=VOLUME_REL), name


@pytest.mark.parametrize("index", [14, 24])
def test_a_leg_that_fills_its_box_less_still_stands_on_the_top(tmp_path, index):
    # Generated tables of the set the fill was chosen on (seed 7008): one leg's mask,
    # seen obliquely or cut by the top's edge, fills under 0.65 of its box; it was lifted
    # as a handle, a curved tube beside the table (3D error 9.4% and 8.5%, now 1.4% and
    # 1.3%). A box's parts need only fill half of it; each leg stands within 10 degrees
    # of the true legs' direction.
    from autosweep_cad.graph import load_graph
    from recognition.masks import read_masks
    from recognition.modeling.stage import model_from_masks
    from recognition.synth.engine import SynthConfig, write_scene

    write_scene(SynthConfig(count=30, seed=7008, size=256, families=("table",)), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    graph = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph
    legs = tuple(p.name for p in graph.parts if p.name.startswith("leg_"))
    assert [p.name for p in graph.parts if p.name.startswith("handle_")] == []
    assert len(legs) == 3
    true_dir = _camera_directions(truth)["leg_0"]
    dirs = _camera_directions(graph)
    assert max(angle_deg(dirs[n], true_dir) for n in legs) < 10.0
