"""Scripted edits (autosweep_cad.edit and `autosweep edit`): every operation checked on the
geometry it builds, handles that follow their bodies, and one-line errors that write nothing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autosweep_cad import edit as E
from autosweep_cad.cli import EDIT_OPERATIONS, main
from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import CurveKind, PartKind, load_graph
from autosweep_cad.graph.tube import mesh_part
from autosweep_cad.solids.build import build_part
from tests.helpers import ROOT, cuboid, cylinder, graph

MUG = ROOT / "samples" / "mug.json"
VOL_REL = 0.01  # the tolerance for volume ratios


def volume(g, name):
    return build_part(g.part(name)).volume


def bbox(g, name):
    b = build_part(g.part(name)).bounding_box()
    return np.array(tuple(b.min)), np.array(tuple(b.max))


def surface_gap(body, point):
    """Distance from ``point`` to the surface of a straight vertical circular body."""
    r = body.profile.radius
    return abs(math.hypot(point[0], point[1]) - r)


def test_doubling_a_radius_multiplies_the_volume_by_four(mug):
    v0 = volume(mug, "body_0")
    g = E.set_value(mug, "body_0.profile.radius", 80.0)
    assert volume(g, "body_0") / v0 == pytest.approx(4.0, rel=VOL_REL)
    g2 = E.apply_op(mug, "size:body_0:radius=80")
    assert g2.part("body_0") == g.part("body_0")


def test_handle_follows_a_resized_body(mug):
    """The handle's two ends keep their place relative to the body's surface and height."""
    h0 = mug.part("handle_0")
    gap0 = [surface_gap(mug.part("body_0"), h0.trajectory.points[i]) for i in (0, -1)]
    g = E.set_value(mug, "body_0.profile.radius", 60.0)
    h = g.part("handle_0")
    for i, gap in zip((0, -1), gap0):
        # as deep in the wall as before (4 mm), at the same height
        assert surface_gap(g.part("body_0"), h.trajectory.points[i]) == pytest.approx(gap, abs=1e-6)
        assert h.trajectory.points[i][2] == pytest.approx(h0.trajectory.points[i][2], abs=1e-6)
    # the handle only moved outward with the surface: same shape, same reach
    d = np.array(h.trajectory.points) - np.array(h0.trajectory.points)
    assert np.allclose(d, [20.0, 0, 0], atol=1e-6)
    assert volume(g, "handle_0") == pytest.approx(volume(mug, "handle_0"), rel=1e-6)
    # taller body: the ends keep their height fraction, the handle stays touching
    g = E.set_height(mug, "body_0", 190.0)
    lo, hi = bbox(g, "body_0")
    assert hi[2] - lo[2] == pytest.approx(190.0, abs=1e-3)
    pts = g.part("handle_0").trajectory.points
    assert pts[0][2] == pytest.approx(76 * 2, abs=1e-6) and pts[-1][2] == pytest.approx(20 * 2, abs=1e-6)
    assert all(surface_gap(g.part("body_0"), pts[i]) == pytest.approx(4.0) for i in (0, -1))
    # stretched along the line between its ends, its reach out from the body kept
    assert max(p[0] for p in pts) == pytest.approx(max(p[0] for p in mug.part("handle_0").trajectory.points))


def test_handle_follows_a_tapered_and_a_bent_body(mug):
    g = E.taper(mug, "body_0", 0.7)
    assert g.part("body_0").scales == (1.0, 0.7)
    body = g.part("body_0")
    for p in (g.part("handle_0").trajectory.points[i] for i in (0, -1)):
        r_here = body.profile.radius * (1 - 0.3 * p[2] / 95)
        assert math.hypot(p[0], p[1]) == pytest.approx(r_here - 4.0, rel=1e-3)  # 4 mm into the wall
    # bent: the handle's ends stay inside the bent body
    g = E.bend(mug, "body_0", 30.0)
    body = build_part(g.part("body_0"))
    from OCP.BRepClass3d import BRepClass3d_SolidClassifier
    from OCP.gp import gp_Pnt
    from OCP.TopAbs import TopAbs_IN

    for p in (g.part("handle_0").trajectory.points[i] for i in (0, -1)):
        c = BRepClass3d_SolidClassifier(body.wrapped, gp_Pnt(*p), 1e-6)
        assert c.State() == TopAbs_IN


def test_lamp_stem_and_shade_ride_on_a_taller_base():
    lamp = load_graph(ROOT / "samples" / "lamp.json")
    g = E.set_length(lamp, "base_0", 50.0)
    # one anchor each (3 mm into the base's top): stem and shade move up by the growth
    for name in ("stem_0", "shade_0"):
        old = np.array(lamp.part(name).trajectory.points)
        new = np.array(g.part(name).trajectory.points)
        assert np.allclose(new - old, [0, 0, 25.0], atol=1e-6), name


def test_scale_uniform_and_along_axis():
    g = graph(cylinder(radius=10, points=((0, 0, 0), (0, 0, 100))))
    v0 = volume(g, "body_0")
    assert volume(E.scale(g, "body_0", 2.0), "body_0") / v0 == pytest.approx(8.0, rel=VOL_REL)
    s = E.scale(g, "body_0", 2.0, along_axis=True)
    assert volume(s, "body_0") / v0 == pytest.approx(2.0, rel=VOL_REL)
    assert s.part("body_0").profile.radius == 10.0
    # uniform scaling carries the children: a mug scaled x0.5 keeps the handle in place
    mug = load_graph(MUG)
    half = E.scale(mug, "body_0", 0.5)
    assert half.part("handle_0").profile.radius == pytest.approx(2.75)
    assert half.part("handle_0").trajectory.points[0] == pytest.approx((18.0, 0.0, 38.0))


def test_constant_scale_off_origin_stays_on_its_axis():
    """Regression: a constant scale other than 1 used to shrink the profile about the origin."""
    g = graph(cylinder(radius=10, points=((0, 0, 50), (0, 0, 150)), scales=(0.5, 0.5)))
    lo, hi = bbox(g, "body_0")
    assert lo == pytest.approx([-5, -5, 50], abs=1e-6) and hi == pytest.approx([5, 5, 150], abs=1e-6)


def test_length_and_height():
    g = graph(cylinder(radius=10, points=((0, 0, 0), (0, 0, 100))))
    g2 = E.set_length(g, "body_0", 40.0)
    assert g2.part("body_0").trajectory.points[-1] == pytest.approx((0, 0, 40))
    curved = graph(cylinder(radius=5, points=[(0, 0, 0), (20, 0, 40), (60, 0, 60)], curve=CurveKind.SPLINE))
    c2 = E.set_length(curved, "body_0", 150.0)
    assert E.arc_length(c2.part("body_0")) == pytest.approx(150.0, rel=1e-4)
    c3 = E.set_height(curved, "body_0", 100.0)
    z = mesh_part(c3.part("body_0")).vertices[:, 2]
    assert z.max() - z.min() == pytest.approx(100.0, abs=1e-3)
    with pytest.raises(BadInputError, match="horizontal"):
        E.set_height(graph(cylinder(points=((0, 0, 10), (100, 0, 10)))), "body_0", 50)


def test_swapped_profile_gives_a_box_section():
    g = graph(cylinder(radius=10, points=((0, 0, 0), (0, 0, 100))))
    s = E.swap_profile(g, "body_0")
    p = s.part("body_0")
    assert p.kind is PartKind.CUBOID and (p.profile.width, p.profile.height) == (20.0, 20.0)
    solid = build_part(p)
    assert solid.volume == pytest.approx(20 * 20 * 100, rel=1e-6)  # a box, not a cylinder (pi*10^2*100)
    lo, hi = bbox(s, "body_0")
    assert lo == pytest.approx([-10, -10, 0], abs=1e-6) and hi == pytest.approx([10, 10, 100], abs=1e-6)
    # a section through the middle is a square: 4 straight edges of 20 mm
    from build123d import Plane

    section = solid.intersect(Plane.XY.offset(50))
    edges = section.edges()
    assert len(edges) == 4 and all(e.geom_type.name == "LINE" and e.length == pytest.approx(20.0) for e in edges)
    back = E.swap_profile(s, "body_0")
    assert back.part("body_0").kind is PartKind.CYLINDER and back.part("body_0").profile.radius == 10.0
    rect = E.apply_op(g, "swap:body_0:width=30,height=10")
    assert volume(rect, "body_0") == pytest.approx(30 * 10 * 100, rel=1e-6)


def test_taper_changes_the_volume_as_a_cone_frustum():
    g = graph(cylinder(radius=10, points=((0, 0, 0), (0, 0, 100))))
    t = E.taper(g, "body_0", 0.5)
    frustum = math.pi * 100 / 3 * (10**2 + 10 * 5 + 5**2)
    assert volume(t, "body_0") == pytest.approx(frustum, rel=VOL_REL)
    law = E.apply_op(g, "taper:body_0:1,0.8,1")
    assert law.part("body_0").scales == (1.0, 0.8, 1.0)


def test_bend_and_straighten():
    g = graph(cuboid(width=10, height=6, points=((0, 0, 0), (0, 0, 100))))
    b = E.bend(g, "box_0", 90.0)
    pts = np.array(b.part("box_0").trajectory.points)
    r = 100 / (math.pi / 2)
    assert pts[-1] == pytest.approx([r, 0, r], abs=1e-6)  # quarter circle towards +x
    assert E.arc_length(b.part("box_0")) == pytest.approx(100.0, rel=1e-4)
    assert volume(b, "box_0") == pytest.approx(10 * 6 * 100, rel=VOL_REL)  # Pappus: same volume
    s = E.straighten(b, "box_0")
    assert s.part("box_0").trajectory.curve is CurveKind.LINE
    # back to the start, to within the spline's end-tangent error (0.023 mm over 100 mm at 17 points)
    assert np.array(s.part("box_0").trajectory.points) == pytest.approx(
        np.array(g.part("box_0").trajectory.points), abs=0.05
    )
    with pytest.raises(PartGraphError, match="self-intersect"):
        E.bend(graph(cylinder(radius=30, points=((0, 0, 0), (0, 0, 60)))), "body_0", 300)


def test_move_and_rotate_carry_the_subtree(mug):
    m = E.move(mug, "body_0", (10, 0, 5))
    for name in ("body_0", "handle_0"):
        d = np.array(m.part(name).trajectory.points) - np.array(mug.part(name).trajectory.points)
        assert np.allclose(d, [10, 0, 5])
    r = E.rotate(mug, "body_0", "z", 90)
    assert r.part("handle_0").trajectory.points[0] == pytest.approx((0, 36, 76), abs=1e-9)
    assert r.part("handle_0").trajectory.plane.normal == pytest.approx((-1, 0, 0), abs=1e-12)
    assert volume(r, "handle_0") == pytest.approx(volume(mug, "handle_0"), rel=1e-6)
    lo, hi = bbox(r, "handle_0")
    assert lo[1] > 30 and abs(lo[0]) < 6  # now on the +y side
    two = E.edit_graph(E.duplicate(mug, "handle_0", "handle_1"), [("op", "rotate:handle_1:z:180:0,0,0")])
    assert two.part("handle_1").trajectory.points[0] == pytest.approx((-36, 0, 76), abs=1e-9)
    tilt = E.rotate(mug, "handle_0", (0, 1, 0), 10)
    assert tilt.part("body_0") == mug.part("body_0")


def test_place_moves_the_whole_object_rigidly_and_renames_it(mug):
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    p = E.place(mug, turn, (100, 0, 0), prefix="other_")
    assert p.names == ("other_body_0", "other_handle_0") and p.part("other_handle_0").parent == "other_body_0"
    assert p.part("other_handle_0").trajectory.points[0] == pytest.approx((100, 36, 76), abs=1e-9)
    assert volume(p, "other_handle_0") == pytest.approx(volume(mug, "handle_0"), rel=1e-6)
    with pytest.raises(BadInputError, match="proper rotation"):
        E.place(mug, np.diag([1.0, 1.0, -1.0]), (0, 0, 0))


def test_duplicate_delete_add(mug):
    d = E.duplicate(mug, "handle_0", "handle_1", offset=(0, 0, 5))
    assert d.names == ("body_0", "handle_0", "handle_1")
    assert d.part("handle_1").parent == "body_0"
    assert volume(d, "handle_1") == pytest.approx(volume(mug, "handle_0"), rel=1e-9)
    x = E.delete(d, "handle_1")
    assert x == mug
    with pytest.raises(BadInputError, match="has children"):
        E.delete(mug, "body_0")
    lid = cylinder("lid_0", radius=42, points=((0, 0, 95), (0, 0, 99)), parent="body_0")
    a = E.add(mug, lid)
    assert a.names[-1] == "lid_0" and volume(a, "lid_0") == pytest.approx(math.pi * 42**2 * 4, rel=1e-6)
    assert E.apply_op(mug, "add:" + json.dumps(lid.to_dict())) == a
    with pytest.raises(BadInputError, match="already exists"):
        E.add(a, lid)


@pytest.mark.parametrize(
    "text, match",
    [
        ("body_0.profile.radius=-3", r"^body_0.profile.radius: must be > 0 \(got -3\)$"),
        ("body_0.profile.radiuss=3", "unknown field 'radiuss'"),
        ('body_0.profile.radius="big"', "must be a number"),
        ("body_0.trajectory.points[7]=[0,0,1]", "no such index"),
        ("nope_0.profile.radius=3", "no part named 'nope_0'"),
        ("body_0.trajectory.points[1]=[0,5,95]", "off the trajectory plane"),
        ("body_0.parent=handle_0", "parent cycle"),
        ("body_0.profile.shape=rectangle", "unknown field .radius."),
        ("body_0", "expected PATH=VALUE"),
    ],
)
def test_bad_set_is_one_line(mug, text, match):
    with pytest.raises(BadInputError, match=match) as info:
        E.edit_graph(mug, [("set", text)])
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "text, match",
    [
        ("grow:body_0:2", "unknown operation 'grow'"),
        ("scale:body_0:-2", "factor must be a number > 0"),
        ("scale:nope:2", "no part named 'nope'"),
        ("size:body_0:width=3", "only a radius"),
        ("move:body_0:1,2", "three numbers"),
        ("bend:handle_0:400", "within -350..350"),
        ("rotate:body_0:90", "AXIS"),
        ("duplicate:handle_0:body_0", "already exists"),
        ("add:{not json", "not valid JSON"),
        ("bend:body_0:150", "self-intersect"),  # a 36 mm bend radius on a 40 mm body
    ],
)
def test_bad_op_is_one_line(mug, text, match):
    with pytest.raises(BadInputError, match=match) as info:
        E.apply_op(mug, text)
    assert "\n" not in str(info.value)


def test_set_value_types_and_rename(mug):
    g = E.edit_graph(mug, [("set", "body_0.color=#ff0000"), ("set", "name=cup"), ("set", "body_0.name=cup_0")])
    assert g.name == "cup" and g.part("cup_0").color == "#FF0000" and g.part("handle_0").parent == "cup_0"
    g = E.edit_graph(mug, [("set", "body_0.trajectory.points[1][2]=120")])
    assert g.part("body_0").trajectory.points[1] == (0.0, 0.0, 120.0)
    assert g.part("handle_0").trajectory.points[0][2] == pytest.approx(76 * 120 / 95)


def test_cli_operations_list_matches_the_library():
    assert {u.split(":")[0] for u in EDIT_OPERATIONS} == set(E.OPERATIONS)


def test_cli_edit_writes_the_edited_graph(tmp_path, capsys):
    out = tmp_path / "mug2"
    code = main(
        ["edit", str(MUG), "-o", str(out), "--set", "body_0.profile.radius=60", "--op", "height:body_0:120", "-q"]
    )
    assert code == 0, capsys.readouterr().err
    g = load_graph(out / "parts.json")
    assert g.part("body_0").profile.radius == 60.0
    assert g.part("body_0").trajectory.points[-1][2] == pytest.approx(120.0)
    assert {"model.step", "model.stl", "model_build123d.py", "model_cadquery.py"} <= {p.name for p in out.iterdir()}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--set", "body_0.profile.radius=-3"], "error: body_0.profile.radius: must be > 0 (got -3)\n"),
        (["--op", "scale:body_0:zero"], "error: scale body_0: the factor must be a number > 0 (got 'zero')\n"),
        (["--op", "bend:body_0:150"], None),
        ([], "error: edit: no edits given (use --set PATH=VALUE or --op OP)\n"),
    ],
)
def test_cli_bad_edit_exits_2_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "o"
    code = main(["edit", str(MUG), "-o", str(out), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ")
    if message is not None:
        assert err == message
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == []
