"""3-Sweep strokes (recognition.modeling.strokes): strokes -> masks -> a part, against the
true part of a generated scene; strokes that cannot define a profile; the studio's
``strokes`` action.

The strokes are derived from the truth as bench/bench_strokes.py derives them (its
``true_strokes``, loaded from the file), so the test and the benchmark agree on what a
hand's strokes are.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import Circle, load_graph
from recognition.masks import Instance, MaskClass, MaskSet, load_photo, read_masks
from recognition.metrics import mask_iou
from recognition.modeling import model_from_masks
from recognition.modeling.strokes import BoxStrokes, CylinderStrokes, masks_from_strokes
from recognition.synth.engine import SynthConfig, write_scene
from tests.helpers import ROOT, bench_module

#: Generated scenes (512 px, no clutter), as bench/bench_strokes.py makes them (its noise
#: seeded by the scene's seed). The modeling stage's own box fit misses some boxes by more
#: than 3 % even from their true masks (the benchmark's table), so the box is one it fits.
CAN_SEED, BOX_SEED = 502, 14
#: Boxes whose skeleton bends (a fat box's medial axis runs into its corners), so that the
#: modeling stage weighs a bent reading against the line: the line's length must still be
#: the box fit's. Before it was (bench_strokes seed 500, true masks), these came out 97 %
#: and 40 % too long: the mask's exit along the axis is a far corner's, not the far face's.
BENT_SKELETON_BOX_SEEDS = (509, 503)


BENCH = bench_module("bench_strokes")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = {}
    for family, seed in (("can", CAN_SEED), ("box", BOX_SEED)):
        d = tmp_path_factory.mktemp(family)
        write_scene(SynthConfig(count=1, seed=seed, size=512, families=(family,), clutter=False), 0, d)
        scene = d / "scene_000000"
        out[family] = (load_photo(scene / "image.jpg"), load_graph(scene / "parts.json"), read_masks(scene / "masks"))
    return out


def _modeled(image, truth, strokes):
    got = masks_from_strokes(image, strokes)
    body, prof = (
        (MaskClass.CYLINDER_BODY, MaskClass.CYLINDER_PROFILE)
        if got.cylinder
        else (MaskClass.CUBOID_BODY, MaskClass.CUBOID_PROFILE)
    )
    masks = MaskSet(
        image.shape[1],
        image.shape[0],
        (Instance(body, 0, got.body, "strokes"), Instance(prof, 0, got.profile, "strokes")),
    )
    return got, model_from_masks(masks, focal_px=BENCH._camera(truth).fx).graph


@pytest.mark.parametrize(
    ("family", "noise", "tolerance"), [("can", 0.0, 0.03), ("box", 0.0, 0.03), ("can", 3.0, 0.05), ("box", 3.0, 0.05)]
)
def test_strokes_give_the_true_part(scenes, family, noise, tolerance):
    image, truth, true_masks = scenes[family]
    strokes = BENCH.true_strokes(truth, np.random.default_rng(CAN_SEED if family == "can" else BOX_SEED), noise)
    got, graph = _modeled(image, truth, strokes)
    assert graph.parts[0].kind is truth.parts[0].kind and graph.parts[0].trajectory.curve.value == "line"
    want, have = BENCH.measures(truth), BENCH.measures(graph)
    for key in want:
        assert have[key] == pytest.approx(want[key], rel=tolerance), key
    # The masks themselves are the scene's: the body holds the profile.
    assert mask_iou(got.body, true_masks.bodies[0].mask) >= 0.9
    assert mask_iou(got.profile, true_masks.profiles[0].mask) >= 0.9
    assert not (got.profile & ~got.body).any()


#: A can (bench_strokes seed 500, ±3 px) whose silhouette length search picked x1.25 of
#: the end-cap estimate (29 % too long) although the stroked far end was within 1 px.
LONG_SEARCH_CAN_SEED = 500


def test_the_stroked_far_end_gives_a_cans_length(tmp_path):
    write_scene(
        SynthConfig(count=1, seed=LONG_SEARCH_CAN_SEED, size=512, families=("can",), clutter=False), 0, tmp_path
    )
    scene = tmp_path / "scene_000000"
    image, truth = load_photo(scene / "image.jpg"), load_graph(scene / "parts.json")
    got = masks_from_strokes(image, BENCH.true_strokes(truth, np.random.default_rng(LONG_SEARCH_CAN_SEED), 3.0))
    masks = MaskSet(
        image.shape[1],
        image.shape[0],
        (
            Instance(MaskClass.CYLINDER_BODY, 0, got.body, "strokes"),
            Instance(MaskClass.CYLINDER_PROFILE, 0, got.profile, "strokes"),
        ),
    )
    focal = BENCH._camera(truth).fx
    want = BENCH.measures(truth)
    alone = BENCH.measures(model_from_masks(masks, focal_px=focal).graph)
    ends = {masks.bodies[0].name: got.far_end}
    hinted = BENCH.measures(model_from_masks(masks, focal_px=focal, ends=ends).graph)
    # From the masks alone the length is off by more than the benchmark's 3 %; from the
    # far end, within it, and the radius is the same fit's.
    assert abs(alone["length"] / want["length"] - 1) > BENCH.TOLERANCE
    assert hinted["length"] == pytest.approx(want["length"], rel=BENCH.TOLERANCE)
    assert hinted["radius"] == pytest.approx(want["radius"], rel=BENCH.TOLERANCE)
    # The far end is where the fitted axis ends: the last point of the masks' axis.
    assert got.far_end == tuple(got.axis[-1])


@pytest.mark.parametrize(
    ("ends", "error"),
    [
        ({"cylinder_body_9": (10, 10)}, r"^ends\['cylinder_body_9'\]: names no body mask"),
        ({"cylinder_body_0": (10,)}, r"^ends\['cylinder_body_0'\]: must be an x, y pixel pair"),
        ({"cylinder_body_0": (10, 900)}, r"^ends\['cylinder_body_0'\]: \(10, 900\) is off the 512x512 masks"),
    ],
)
def test_a_bad_far_end_is_one_sentence(scenes, ends, error):
    image, truth, true_masks = scenes["can"]
    with pytest.raises(BadInputError, match=error):
        model_from_masks(true_masks, focal_px=BENCH._camera(truth).fx, ends=ends)


@pytest.mark.parametrize("seed", BENT_SKELETON_BOX_SEEDS)
def test_box_with_a_bent_skeleton_keeps_the_box_fits_length(tmp_path, seed):
    write_scene(SynthConfig(count=1, seed=seed, size=512, families=("box",), clutter=False), 0, tmp_path)
    scene = tmp_path / "scene_000000"
    truth = load_graph(scene / "parts.json")
    graph = model_from_masks(read_masks(scene / "masks"), focal_px=BENCH._camera(truth).fx).graph
    assert graph.parts[0].trajectory.curve.value == "line"
    want, have = BENCH.measures(truth), BENCH.measures(graph)
    for key in want:  # the benchmark's tolerance, scale-free (over the visible end's depth)
        assert have[key] == pytest.approx(want[key], rel=BENCH.TOLERANCE), key


def test_edges_snap_a_stroked_ellipse_back(scenes):
    # Strokes 3 px too wide all round: the rim's edges bring the profile back.
    image, truth, true_masks = scenes["can"]
    exact = BENCH.true_strokes(truth, np.random.default_rng(0), 0.0)
    across = np.asarray(exact.across, dtype=float)
    centre = across.mean(axis=0)
    wide = CylinderStrokes(centre + (across - centre) * 1.06, exact.width, exact.axis)
    raw = masks_from_strokes(image, wide).profile
    assert mask_iou(raw, true_masks.profiles[0].mask) >= 0.95


W = [[100.0, 100.0], [200.0, 100.0]]
AXIS = [[150.0, 100.0], [150.0, 300.0]]


@pytest.mark.parametrize(
    ("strokes", "name"),
    [
        (CylinderStrokes([[100, 100], [104, 100]], [102, 102], AXIS), "across stroke"),
        (CylinderStrokes([[100, 100], [600, 100]], [150, 120], AXIS), "across stroke"),
        (CylinderStrokes([[-5, 100], [200, 100]], [150, 120], AXIS), "across stroke"),
        (CylinderStrokes(W, [[150, 100.5]], AXIS), "width stroke"),
        (CylinderStrokes(W, [[260, 120]], AXIS), "width stroke"),
        (CylinderStrokes(W, [[150, 120]], [[150, 100], [150, 104]]), "axis stroke"),
        (CylinderStrokes(W, [[150, 120]], [[150, 100], [150, 300], [250, 200], [100, 200]]), "axis stroke"),
        (CylinderStrokes(W, [[150, 120]], [[150.0, 100.0], [math.nan, 300.0]]), "axis stroke"),
        (CylinderStrokes(W, [[150, 120]], [[150, 100]]), "axis stroke"),
        (BoxStrokes([[100, 100], [200, 100], [300, 100]], AXIS), "corners stroke"),
        (BoxStrokes([[100, 100], [103, 100], [103, 200]], AXIS), "corners stroke"),
        (BoxStrokes([[100, 100], [200, 100]], AXIS), "corners stroke"),
    ],
    ids=[
        "across-too-short",
        "across-off-photo",
        "across-negative",
        "width-on-diameter",
        "width-beyond-ends",
        "axis-too-short",
        "axis-self-crossing",
        "axis-not-finite",
        "axis-one-point",
        "corners-collinear",
        "corners-side-too-short",
        "corners-two-points",
    ],
)
def test_bad_strokes_are_one_sentence(scenes, strokes, name):
    image = scenes["can"][0]
    with pytest.raises(BadInputError) as err:
        masks_from_strokes(image, strokes)
    text = str(err.value)
    assert text.startswith(name + ":") and "\n" not in text and len(text) < 200


# ------------------------------------------------------------------ the studio


def _mug_strokes(masks: MaskSet) -> CylinderStrokes:
    """Strokes on the sample mug's body, read from its true masks: the rim's ellipse (its
    major axis and the end of its minor), and the axis from its centre down to the body
    mask's bottom less the rim's minor semi-axis."""
    import cv2

    prof = masks.of(MaskClass.CYLINDER_PROFILE)[0].mask
    body = max(masks.bodies, key=lambda i: i.area).mask  # the mug's body; the other is its handle
    contours, _ = cv2.findContours(prof.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = max(contours, key=len).reshape(-1, 2).astype(np.float32) + 0.5
    (cx, cy), (d1, d2), ang = cv2.fitEllipse(outline)
    u = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
    if d2 > d1:
        d1, d2, u = d2, d1, np.array([-u[1], u[0]])
    c = np.array([cx, cy])
    v = np.array([-u[1], u[0]])
    v = v if v[1] > 0 else -v  # down the photo, into the body
    bottom = float(np.nonzero(body[:, int(cx)])[0].max())
    end = np.array([cx, bottom - d2 / 2])
    return CylinderStrokes(np.array([c - u * d1 / 2, c + u * d1 / 2]), c + v * d2 / 2, np.array([c, end]))


def test_studio_strokes_add_a_part(tmp_path):
    from autosweep_cad.pipeline.studio.actions import act
    from autosweep_cad.pipeline.studio.session import Session

    session = Session.open_photo(ROOT / "samples" / "mug.jpg", tmp_path / "out", masks=ROOT / "samples" / "mug_masks")
    try:
        first = session.current
        body = next(p for p in first.result.graph.parts if p.parent is None)
        strokes = _mug_strokes(first.work.masks)
        doc = {
            "op": "strokes",
            "kind": "cylinder",
            "across": np.asarray(strokes.across).tolist(),
            "width": [np.asarray(strokes.width).tolist()],
            "axis": np.asarray(strokes.axis).tolist(),
        }
        # On the mug's own body, the strokes outline a part already there.
        with pytest.raises(BadInputError, match="already modeled"):
            act(session, doc)
        assert session.current is first
        act(session, {"op": "delete_part", "part": body.name})
        without = session.current
        assert len(without.result.graph.parts) == len(first.result.graph.parts) - 1
        said = act(session, doc)
        assert said.startswith("The strokes gave cylinder_body_") and said.endswith("now.")
        now = session.current
        assert len(now.result.graph.parts) == len(first.result.graph.parts)
        back = next(p for p in now.result.graph.parts if p.parent is None)
        assert isinstance(back.profile, Circle) and isinstance(body.profile, Circle)
        # The stroked masks are the mug's (the strokes were read off them), and the body
        # fitted from them is the one deleted (the model is the same size, 100 mm across).
        new_body = next(i for i in now.work.masks.instances if i.name == said.split()[3].rstrip(","))
        assert mask_iou(new_body.mask, max(first.work.masks.bodies, key=lambda i: i.area).mask) >= 0.9
        assert back.profile.radius == pytest.approx(body.profile.radius, rel=0.05)
        # Bad strokes: one sentence, the session unchanged.
        with pytest.raises(BadInputError, match=r"^width stroke: "):
            act(session, {**doc, "width": [doc["across"][0]]})
        with pytest.raises(BadInputError, match=r"^axis stroke: must be"):
            act(session, {**doc, "axis": "down"})
        assert session.current is now
    finally:
        session.close()


def test_a_stroked_parts_far_end_is_kept_saved_and_reopened(tmp_path):
    from autosweep_cad.pipeline.studio.session import STUDIO_FILE, Session

    out = tmp_path / "out"
    session = Session.open_photo(ROOT / "samples" / "mug.jpg", out, masks=ROOT / "samples" / "mug_masks")
    try:
        body = next(p for p in session.current.result.graph.parts if p.parent is None)
        strokes = _mug_strokes(session.current.work.masks)
        session.delete_part(body.name)
        stroked = session.add_strokes(strokes)
        ((name, end),) = stroked.work.ends
        # The new body's, at the snapped end of its axis stroke.
        assert stroked.note.startswith(f"the strokes gave {name}, ")
        assert end == masks_from_strokes(session.image, strokes).far_end
        # An unrelated correction (the handle deleted) keeps it, and the fit with it.
        handle = next(p for p in stroked.result.graph.parts if p.parent is not None)
        kept = session.delete_part(handle.name)
        assert kept.work.ends == stroked.work.ends
        session.save()
        saved = json.loads((out / STUDIO_FILE).read_text())
        assert saved["ends"] == {name: list(end)}
        # Erasing part of the stroked body: the strokes no longer describe it.
        mask = next(i for i in kept.work.masks.bodies if i.name == name).mask
        ys, xs = np.nonzero(mask)
        erased = session.paint(name, [[float(xs.mean()), float(ys.max()) - 2]], 6, erase=True)
        assert erased.work.ends == ()
    finally:
        session.close()
    reopened = Session.reopen(out)
    try:
        assert reopened.current.work.ends == kept.work.ends
        assert (reopened.current.folder / "parts.json").read_text() == (out / "parts.json").read_text()
    finally:
        reopened.close()


@pytest.mark.parametrize(
    ("ends", "what"),
    [
        ({"cylinder_body_7": [10, 10]}, "gives an end to a body that masks/ does not hold"),
        ({"cylinder_body_0": [10]}, "ends are not a map of body masks to [x, y] pixels on the photo"),
        ({"cylinder_body_0": [10, 1e9]}, "ends are not a map of body masks to [x, y] pixels on the photo"),
        (["cylinder_body_0"], "ends are not a map of body masks to [x, y] pixels on the photo"),
    ],
)
def test_a_saved_folder_with_damaged_ends_is_refused_in_one_line(tmp_path, ends, what):
    from autosweep_cad.pipeline.studio.session import Session
    from tests.pipeline.test_studio import _saved_by_hand

    folder = _saved_by_hand(tmp_path / "out", ends=ends)
    with pytest.raises(BadInputError) as err:
        Session.reopen(folder)
    text = str(err.value)
    assert what in text and text.startswith(str(folder)) and "\n" not in text
