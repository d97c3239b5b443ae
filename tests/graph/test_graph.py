"""Part graph: schema, validation rules and a lossless JSON round trip."""

from __future__ import annotations

import json
import math

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import (
    Camera,
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
    graph_schema,
    load_graph,
    save_graph,
)
from tests.helpers import SAMPLES, cuboid, cylinder, graph


def test_shipped_schema_is_a_valid_json_schema():
    jsonschema.Draft202012Validator.check_schema(graph_schema())


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.stem)
def test_samples_are_valid_and_normalized(path):
    g = load_graph(path)
    jsonschema.validate(json.loads(path.read_text()), graph_schema())
    # The samples are stored in normal form: writing them back changes nothing.
    assert g.to_json() == path.read_text()


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.stem)
def test_save_load_round_trip_is_lossless(path, tmp_path):
    g = load_graph(path)
    save_graph(g, tmp_path / "g.json")
    assert load_graph(tmp_path / "g.json") == g
    assert [p.name for p in tmp_path.iterdir()] == ["g.json"], "no temporary file left behind"


finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
size = st.floats(min_value=0.5, max_value=500, allow_nan=False)


@st.composite
def graphs(draw):
    parts = []
    for i in range(draw(st.integers(1, 4))):
        z0 = draw(finite)
        length = draw(st.floats(1.0, 1e3))
        x = draw(finite)
        pts = ((x, 0.0, z0), (x, 0.0, z0 + length))
        traj = Trajectory(CurveKind.LINE, TrajectoryPlane((x, 0.0, z0), (0.0, 1.0, 0.0)), pts)
        scales = tuple(draw(st.lists(st.floats(0.2, 5.0), min_size=2, max_size=30)))
        if draw(st.booleans()):
            prof, kind = Circle(draw(size)), PartKind.CYLINDER
        else:
            prof, kind = Rectangle(draw(size), draw(size), draw(st.floats(-180, 180))), PartKind.CUBOID
        color = draw(st.none() | st.from_regex(r"#[0-9A-F]{6}", fullmatch=True))
        parent = f"part_{i - 1}" if i and draw(st.booleans()) else None
        parts.append(Part(f"part_{i}", kind, prof, traj, scales, parent=parent, color=color))
    cam = None
    if draw(st.booleans()):
        cam = Camera.look_at(
            (draw(finite), -2000.0, draw(finite)),
            (0.0, 0.0, 0.0),
            width=draw(st.integers(16, 4000)),
            height=draw(st.integers(16, 4000)),
            vfov_deg=draw(st.floats(10, 120)),
        )
    return PartGraph(parts=tuple(parts), camera=cam, name=draw(st.from_regex(r"[a-z_][a-z0-9_]{0,10}", fullmatch=True)))


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_random_graphs_round_trip_exactly(g):
    back = PartGraph.from_json(g.to_json())
    assert back == g
    assert back.to_json() == g.to_json()


def _doc():
    return graph(cylinder(), cuboid(points=((50, 0, 0), (50, 0, 40)))).to_dict()


def _where(doc) -> str:
    with pytest.raises(PartGraphError) as info:
        PartGraph.from_dict(doc)
    return str(info.value)


def test_errors_name_the_part_and_field():
    doc = _doc()
    doc["parts"][0]["profile"]["radius"] = -3
    assert _where(doc) == "body_0.profile.radius: must be > 0 (got -3)"
    doc = _doc()
    doc["parts"][1]["profile"]["width"] = 0
    assert _where(doc).startswith("box_0.profile.width: must be > 0")
    doc = _doc()
    doc["parts"][0]["kind"] = "sphere"
    assert _where(doc).startswith("body_0.kind: must be one of cylinder, cuboid")
    doc = _doc()
    doc["parts"][0]["kind"] = "cuboid"
    assert _where(doc).startswith("body_0.kind: a cuboid needs a rectangle profile")
    doc = _doc()
    doc["camera"] = {"width": 10}
    assert _where(doc).startswith("camera: missing field")
    doc = _doc()
    doc["parts"][0]["scales"] = [1.0]
    assert _where(doc) == "body_0.scales: needs at least 2 items (got 1)"
    doc = _doc()
    doc["parts"][0]["trajectory"]["points"] = [[0, 0, 0]]
    assert _where(doc) == "body_0.trajectory.points: needs at least 2 items (got 1)"
    doc = _doc()
    doc["parts"][0]["wobble"] = 1
    assert _where(doc) == "body_0: unknown field 'wobble'"


def test_non_finite_numbers_are_refused():
    for bad in (math.nan, math.inf, -math.inf):
        doc = _doc()
        doc["parts"][0]["trajectory"]["points"][1][2] = bad
        assert _where(doc).startswith("body_0.trajectory.points[1][2]: must be a finite number")
    with pytest.raises(PartGraphError, match="finite"):
        PartGraph.from_json(json.dumps(_doc()).replace("100.0", "NaN"))


@pytest.mark.parametrize("name", ["../x", "", "a b", "1abc", "x/y", "é", "a" * 65])
def test_unsafe_names_are_refused(name):
    doc = _doc()
    doc["parts"][0]["name"] = name
    assert "not a safe name" in _where(doc)


def test_semantic_rules():
    doc = _doc()
    doc["parts"][1]["name"] = "body_0"
    assert _where(doc) == "body_0.name: duplicate part name 'body_0'"
    doc = _doc()
    doc["parts"][1]["parent"] = "nothing"
    assert _where(doc) == "box_0.parent: no part named 'nothing'"
    doc = _doc()
    doc["parts"][0]["parent"], doc["parts"][1]["parent"] = "box_0", "body_0"
    assert "parent cycle" in _where(doc)
    doc = _doc()
    doc["parts"][0]["trajectory"]["points"][1] = [5, 3, 100]
    assert "off the trajectory plane" in _where(doc)
    doc = _doc()
    doc["parts"][0]["trajectory"]["points"] = [[0, 0, 0], [0, 0, 50], [5, 0, 100]]
    assert "off the straight line" in _where(doc)
    doc = _doc()
    doc["parts"][0]["trajectory"]["points"] = [[0, 0, 0], [0, 0, 0]]
    assert "no length" in _where(doc)
    doc = _doc()
    doc["parts"][0]["trajectory"]["plane"]["normal"] = [0, 0, 0]
    assert "zero vector" in _where(doc)
    doc = _doc()
    doc["camera"] = Camera.look_at((0, -500, 100), (0, 0, 0), width=64, height=48, vfov_deg=40).to_dict()
    doc["camera"]["world_from_camera"][0][0] = 2.0
    assert _where(doc).startswith("camera.world_from_camera: upper 3x3 must be a rotation")


def test_load_errors_name_the_file(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"schema": "autosweep.partgraph/1",\n "parts": [}')
    with pytest.raises(BadInputError, match=r"broken.json: not valid JSON \(line 2"):
        load_graph(p)
    with pytest.raises(BadInputError, match="no such file"):
        load_graph(tmp_path / "missing.json")
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(BadInputError, match="not UTF-8"):
        load_graph(p)
    p.write_text("[1, 2]")
    with pytest.raises(PartGraphError, match="must be a JSON object"):
        load_graph(p)
