"""The modeling stage: masks -> part graph -> CAD, checked against synthetic ground truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageDraw

from autosweep_cad.cli import main
from autosweep_cad.graph import load_graph
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import read_masks
from recognition.metrics import mask_iou
from recognition.modeling import ModelingOptions, model_from_masks
from recognition.modeling.labelling import label_instances
from recognition.synth.engine import SynthConfig, write_scene


def _scene(tmp_path: Path, family: str, seed: int, size: int = 256) -> Path:
    write_scene(SynthConfig(count=1, seed=seed, size=size, families=(family,), clutter=False), 0, tmp_path)
    return tmp_path / "scene_000000"


def _union(masks) -> np.ndarray:
    u = np.zeros((masks.height, masks.width), dtype=bool)
    for i in masks.instances:
        u |= i.mask
    return u


def _truth_and_surface(scene: Path):
    """A synthetic scene's true part graph and 4000 points on its true surface."""
    from autosweep_cad.pipeline.evaluate import surface_samples

    gt = np.load(scene / "gt.npz")
    return load_graph(scene / "parts.json"), surface_samples(
        gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0)
    )


def _cap_in_camera(graph, part) -> np.ndarray:
    """The top cap's centre of a straight upright part, in the camera frame."""
    from autosweep_cad.graph.camera import world_to_camera

    top = max(part.trajectory.points, key=lambda p: p[2])
    return world_to_camera(np.array([top]), graph.camera.world_from_camera)[0]


@pytest.mark.parametrize("seed", [3, 4])
def test_cylinder_comes_back_with_its_radius(tmp_path, seed):
    # A single view fixes the model up to a scale about the camera centre, so the radius
    # is compared as seen from the camera: radius over the distance to the profile centre.
    d = _scene(tmp_path, "can", seed)
    truth = load_graph(d / "parts.json")
    part = truth.parts[0]
    res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx)
    got = res.graph.parts[0]
    assert got.kind.value == "cylinder" and got.trajectory.curve.value == "line"
    true_ratio = part.profile.radius * part.scales[-1] / np.linalg.norm(_cap_in_camera(truth, part))
    got_ratio = got.profile.radius / np.linalg.norm(_cap_in_camera(res.graph, got))
    assert got_ratio == pytest.approx(true_ratio, rel=0.02)
    # A regression floor, not the target (the benchmark reports the measured IoU).
    assert mask_iou(model_silhouette(res.graph), _union(read_masks(d / "masks"))) >= 0.85


def test_cuboid_gives_the_focal_length(tmp_path):
    d = _scene(tmp_path, "box", 12)
    truth = load_graph(d / "parts.json")
    res = model_from_masks(read_masks(d / "masks"))
    assert res.focal_estimated
    assert res.focal_px == pytest.approx(truth.camera.fx, rel=0.10)
    assert res.graph.parts[0].kind.value == "cuboid"


def _two_cups(path: Path, swap: bool) -> None:
    """Two cup silhouettes; the profile numbers deliberately cross the body numbers."""
    path.mkdir()
    w, h = 320, 200
    shapes = {"left": (40, 140), "right": (190, 290)}
    for k, side in enumerate(["left", "right"]):
        x0, x1 = shapes[side]
        body = Image.new("L", (w, h), 0)
        dr = ImageDraw.Draw(body)
        dr.rectangle([x0, 50, x1, 170], fill=255)
        dr.ellipse([x0, 30, x1, 70], fill=255)
        dr.ellipse([x0, 150, x1, 190], fill=255)
        body.save(path / f"cylinder_body_{k}.png")
        prof = Image.new("L", (w, h), 0)
        ImageDraw.Draw(prof).ellipse([x0, 30, x1, 70], fill=255)
        prof.save(path / f"cylinder_profile_{(1 - k) if swap else k}.png")


def test_labelling_pairs_profiles_with_their_bodies(tmp_path):
    _two_cups(tmp_path / "m", swap=True)
    labels = label_instances(read_masks(tmp_path / "m"))
    assert [p.name for p in labels.profiles_of["cylinder_body_0"]] == ["cylinder_profile_1"]
    assert [p.name for p in labels.profiles_of["cylinder_body_1"]] == ["cylinder_profile_0"]
    res = model_from_masks(read_masks(tmp_path / "m"), focal_px=400)
    assert len(res.graph.parts) == 2


def test_a_cap_of_the_wrong_kind_still_caps_its_body(tmp_path):
    # A network may call a cylinder's cap a cuboid profile. With no cap of its own kind,
    # the body takes it (at a cost in the labelling) and is modeled as its body's kind.
    import shutil

    from tests.helpers import ROOT

    m = tmp_path / "m"
    shutil.copytree(ROOT / "samples" / "mug_masks", m)
    (m / "cylinder_profile_0.png").rename(m / "cuboid_profile_0.png")
    labels = label_instances(read_masks(m))
    assert [p.name for p in labels.profiles_of["cylinder_body_1"]] == ["cuboid_profile_0"]  # the mug body
    res = model_from_masks(read_masks(m), focal_px=600)
    plain = model_from_masks(read_masks(ROOT / "samples" / "mug_masks"), focal_px=600)
    assert [p.kind.value for p in res.graph.parts] == [p.kind.value for p in plain.graph.parts]
    assert res.graph.parts[0].profile.radius == pytest.approx(plain.graph.parts[0].profile.radius, rel=1e-9)
    assert not any("skipped" in w for w in res.warnings)
    # Given a cap of each kind, the body is modeled from its own kind's.
    shutil.copy(ROOT / "samples" / "mug_masks" / "cylinder_profile_0.png", m / "cylinder_profile_0.png")
    both = model_from_masks(read_masks(m), focal_px=600)
    assert both.graph.parts[0].profile.radius == pytest.approx(plain.graph.parts[0].profile.radius, rel=1e-9)


def test_handle_attaches_to_its_body(tmp_path):
    for seed in range(20, 40):  # the first mug whose handle is in view
        (tmp_path / str(seed)).mkdir()
        d = _scene(tmp_path / str(seed), "mug", seed)
        meta = json.loads((d / "scene.json").read_text())
        if any(e["file"] and e["part"] == "handle_0" for e in meta["instances"]):
            break
    else:
        pytest.fail("no mug with a visible handle in 20 seeds")
    truth = load_graph(d / "parts.json")
    res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx)
    handles = [p for p in res.graph.parts if p.parent is not None]
    assert len(handles) == 1 and handles[0].parent == res.graph.parts[0].name
    assert handles[0].trajectory.curve.value == "spline"


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _photo(path: Path, size=(320, 200)) -> Path:
    Image.new("RGB", size, (120, 130, 140)).save(path)
    return path


def test_run_writes_every_output(tmp_path, capsys):
    _two_cups(tmp_path / "m", swap=False)
    photo = _photo(tmp_path / "p.png")
    code, out, err = _run(["run", photo, "--masks", tmp_path / "m", "-o", tmp_path / "out", "--fov", "40"], capsys)
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [
        "masks",
        "model.3mf",
        "model.glb",
        "model.step",
        "model.stl",
        "model_build123d.py",
        "model_cadquery.py",
        "overlay.png",
        "parts.json",
        "preview.png",
    ]
    g = load_graph(tmp_path / "out" / "parts.json")
    assert g.camera.width == 320 and g.camera.height == 200
    assert sorted(p.name for p in (tmp_path / "out" / "masks").iterdir()) == [
        "cylinder_body_0.png",
        "cylinder_body_1.png",
        "cylinder_profile_0.png",
        "cylinder_profile_1.png",
    ]


def test_run_accepts_coco_json(tmp_path, capsys):
    photo = _photo(tmp_path / "p.png")
    doc = {
        "images": [{"id": 1, "width": 320, "height": 200}],
        "categories": [{"id": 1, "name": "cylinder_body"}, {"id": 2, "name": "cylinder_profile"}],
        "annotations": [],
    }
    ring = [(215 + 75 * math.cos(t), 50 + 20 * math.sin(t)) for t in np.linspace(0, 2 * math.pi, 40, endpoint=False)]
    body = [140, 50, 290, 50, 290, 170, 140, 170]
    doc["annotations"].append(
        {"id": 1, "image_id": 1, "category_id": 1, "segmentation": [body, [c for p in ring for c in p]]}
    )
    doc["annotations"].append(
        {"id": 2, "image_id": 1, "category_id": 2, "segmentation": [[c for p in ring for c in p]]}
    )
    (tmp_path / "labels.json").write_text(json.dumps(doc))
    code, _, err = _run(["run", photo, "--masks", tmp_path / "labels.json", "-o", tmp_path / "out", "-q"], capsys)
    assert code == 0, err
    assert len(load_graph(tmp_path / "out" / "parts.json").parts) == 1


BAD_MASKS = {
    "size_mismatch": (
        lambda m: Image.new("L", (100, 100), 255).save(m / "cylinder_body_5.png"),
        "is 100x100 but the photo is 320x200",
    ),
    "empty_body": (
        lambda m: Image.new("L", (320, 200), 0).save(m / "cylinder_body_5.png"),
        "cylinder_body_5.png: is empty",
    ),
    "bad_name": (lambda m: Image.new("L", (320, 200), 0).save(m / "sphere_0.png"), "name is not <class>_<k>.png"),
    "two_regions": (lambda m: _two_blobs(m / "cuboid_body_0.png"), "has 2 separate regions"),
}


def _two_blobs(path: Path) -> None:
    im = Image.new("L", (320, 200), 0)
    dr = ImageDraw.Draw(im)
    dr.rectangle([10, 10, 60, 60], fill=255)
    dr.rectangle([200, 100, 260, 160], fill=255)
    im.save(path)


@pytest.mark.parametrize("case", sorted(BAD_MASKS))
def test_bad_masks_are_one_line_errors(case, tmp_path, capsys):
    _two_cups(tmp_path / "m", swap=False)
    make, expected = BAD_MASKS[case]
    make(tmp_path / "m")
    photo = _photo(tmp_path / "p.png")
    code, _, err = _run(["run", photo, "--masks", tmp_path / "m", "-o", tmp_path / "out"], capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and expected in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_profile_without_body_and_unreadable_photo(tmp_path, capsys):
    (tmp_path / "m").mkdir()
    Image.new("L", (320, 200), 0).save(tmp_path / "m" / "cylinder_profile_0.png")
    ImageDraw.Draw(im := Image.new("L", (320, 200), 0)).ellipse([10, 10, 90, 40], fill=255)
    im.save(tmp_path / "m" / "cylinder_profile_0.png")
    photo = _photo(tmp_path / "p.png")
    code, _, err = _run(["run", photo, "--masks", tmp_path / "m", "-o", tmp_path / "out"], capsys)
    assert code == 2 and "has profile masks but no body mask" in err
    (tmp_path / "broken.jpg").write_bytes(b"not an image at all")
    code, _, err = _run(["run", tmp_path / "broken.jpg", "--masks", tmp_path / "m", "-o", tmp_path / "out"], capsys)
    assert code == 2 and "broken.jpg: not a readable image" in err
    assert not (tmp_path / "out").exists()


def test_body_without_profile_is_modeled_from_the_side(tmp_path):
    d = _scene(tmp_path, "lying_pipe", 3)
    for p in (d / "masks").glob("cylinder_profile_*.png"):
        p.unlink()
    masks = read_masks(d / "masks")
    res = model_from_masks(masks, focal_px=load_graph(d / "parts.json").camera.fx)
    assert any("modeled as seen from the side" in w for w in res.warnings)
    assert len(res.graph.parts) == 1
    assert mask_iou(model_silhouette(res.graph), _union(masks)) >= 0.8


def test_no_modelable_body_is_nothing_found(tmp_path, capsys):
    (tmp_path / "m").mkdir()
    im = Image.new("L", (320, 200), 0)
    ImageDraw.Draw(im).rectangle([100, 50, 104, 54], fill=255)  # a 5 px speck of a cuboid
    im.save(tmp_path / "m" / "cuboid_body_0.png")
    photo = _photo(tmp_path / "p.png")
    code, _, err = _run(["run", photo, "--masks", tmp_path / "m", "-o", tmp_path / "out"], capsys)
    assert code == 3 and "no part could be modeled" in err
    assert not (tmp_path / "out").exists()


def _box_masks(r: np.ndarray, size: tuple[float, float, float], taper: float, k, shape=(256, 256)):
    """Masks of a box drawn by hand: end face (profile) and box outline, from its pose."""
    import cv2

    w, h, length = size
    u, v, n = r[:, 0], r[:, 1], r[:, 2]
    c = np.array([0.0, 0.0, 1000.0])
    corner = np.array([-u * w - v * h, u * w - v * h, u * w + v * h, -u * w + v * h]) * 0.5
    pts = k.project(np.vstack([c + corner, c - n * length + taper * corner]))
    prof = np.zeros(shape, np.uint8)
    body = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(prof, np.round(pts[:4] * 16).astype(np.int32), 1, shift=4)
    cv2.fillConvexPoly(body, np.round(cv2.convexHull(pts.astype(np.float32))[:, 0] * 16).astype(np.int32), 1, shift=4)
    return prof.astype(bool), body.astype(bool) | prof.astype(bool)


def _tilted(tilt_deg: float, spin_deg: float) -> np.ndarray:
    """A face normal tilted from the view ray towards the image's up (the body below)."""
    from recognition.modeling.profile_fit import rodrigues

    r = rodrigues(np.array([1.0, 0, 0]) * math.radians(90 - tilt_deg))  # normal from -z towards -y
    base = r @ np.column_stack([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    spin = rodrigues(base[:, 2] * math.radians(spin_deg))
    out = spin @ base
    # Right-handed u, v, n with n facing the camera.
    out[:, 1] = np.cross(out[:, 2], out[:, 0])
    return out


@pytest.mark.parametrize(("tilt", "spin", "taper"), [(40, 20, 1.0), (12, 10, 1.0), (35, 20, 1.6), (50, 10, 0.6)])
def test_box_fit_recovers_the_box(tilt, spin, taper):
    # A small, nearly edge-on or tapered end face defeats its vanishing points; the box
    # fit must still find the face's pose from the body's outline.
    from autosweep_cad.graph.camera import Intrinsics
    from recognition.modeling.box_fit import fit_box
    from recognition.modeling.profile_fit import fit_quad

    k = Intrinsics.square(300.0, 256, 256)
    r = _tilted(tilt, spin)
    size = (120.0, 80.0, 200.0)
    prof, body = _box_masks(r, size, taper, k)
    rect, length, got_taper = fit_box(fit_quad(prof, "profile"), prof, body, k)
    angle = math.degrees(math.acos(np.clip(abs(rect.normal @ r[:, 2]), -1, 1)))
    assert angle < 6.0
    assert got_taper == pytest.approx(taper, rel=0.08)
    dims = sorted([rect.width, rect.height])
    assert dims[1] / dims[0] == pytest.approx(120 / 80, rel=0.12)
    assert length / dims[1] == pytest.approx(200 / 120, rel=0.15)


def test_tight_bends_are_thinned_not_straightened():
    # A hook whose fitted sections are too fat for its bend: the sweep keeps its path and
    # is thinned where it bends, instead of being smoothed into a straighter part.
    from autosweep_cad.errors import PartGraphError
    from autosweep_cad.graph import Circle, CurveKind, Part, PartKind, Trajectory, TrajectoryPlane
    from autosweep_cad.graph.axis import check_sweep
    from recognition.modeling.assembly import sweepable

    t = np.linspace(0, math.pi, 24)
    centres = np.column_stack([20 * np.cos(t), np.zeros_like(t), 40 + 20 * np.sin(t)])
    centres = np.vstack([np.column_stack([np.full(8, 20.0), np.zeros(8), np.linspace(0, 38, 8)]), centres])
    part = Part(
        name="hook",
        kind=PartKind.CYLINDER,
        profile=Circle(8.0),
        trajectory=Trajectory(
            CurveKind.SPLINE, TrajectoryPlane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)), tuple(tuple(p) for p in centres)
        ),
        scales=tuple(np.concatenate([np.ones(16), np.full(16, 3.0)])),
    )
    with pytest.raises(PartGraphError):
        check_sweep(part)
    fixed = sweepable(part, centres)
    check_sweep(fixed)
    assert fixed.trajectory.points == part.trajectory.points
    assert max(fixed.scales) < max(part.scales) and fixed.profile.radius == pytest.approx(8.0)


def test_exif_focal_length_is_used(tmp_path):
    # A phone photo's EXIF 35 mm equivalent fixes the camera: 26 mm on a 4000 x 3000
    # frame is 26 / 43.27 x 5000 px; without the tag the focal is estimated.
    from recognition.masks import exif_focal_px

    im = Image.new("RGB", (400, 300), (128, 128, 128))
    exif = Image.Exif()
    exif.get_ifd(0x8769)[41989] = 26
    im.save(tmp_path / "phone.jpg", exif=exif)
    im.save(tmp_path / "plain.jpg")
    assert exif_focal_px(tmp_path / "phone.jpg") == pytest.approx(26 / math.hypot(36, 24) * 500, rel=1e-6)
    assert exif_focal_px(tmp_path / "plain.jpg") is None
    # Through the run: the masks of a synthetic can, the photo tagged.
    d = _scene(tmp_path, "can", 3)
    photo = Image.open(d / "image.jpg")
    photo.save(tmp_path / "can.jpg", exif=exif)
    assert main(["run", str(tmp_path / "can.jpg"), "--masks", str(d / "masks"), "-o", str(tmp_path / "out"), "-q"]) == 0
    want = 26 / math.hypot(36, 24) * math.hypot(*photo.size)
    assert json.loads((tmp_path / "out" / "parts.json").read_text())["camera"]["fx"] == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize("seed", [1, 6])
def test_stacked_parts_are_placed_at_one_depth(tmp_path, seed):
    # A lamp's base and shade are each fitted with their profile at the same reference
    # depth; touching parts must be brought to a common depth, or the model's parts come
    # out at unrelated scales (large 3D error although every silhouette fits).
    from autosweep_cad.pipeline.evaluate import chamfer_error

    d = _scene(tmp_path, "lamp", seed)
    truth, pts = _truth_and_surface(d)

    def error(options: ModelingOptions = ModelingOptions()) -> float:
        res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx, options=options)
        assert len(res.graph.parts) == 3
        return chamfer_error(res.graph, pts, np.random.default_rng(0))

    placed = error()
    apart = error(ModelingOptions(contact_placement=False))
    assert placed < 0.02 and placed < 0.5 * apart


@pytest.mark.parametrize(("tilt", "spin"), [(2, 20), (0, 35)])
def test_box_without_profile_is_modeled(tmp_path, tilt, spin):
    # A book standing with its top at eye level shows no profile: it is modeled as a box
    # whose top is edge-on, with a warning, instead of being skipped. (A regression floor;
    # some turns settle in a worse fit, about 0.88: the benchmark reports the spread.)
    from autosweep_cad.graph.camera import Intrinsics

    k = Intrinsics.square(300.0, 256, 256)
    _, body = _box_masks(_tilted(tilt, spin), (120.0, 40.0, 200.0), 1.0, k)
    (tmp_path / "m").mkdir()
    Image.fromarray(body.astype(np.uint8) * 255).save(tmp_path / "m" / "cuboid_body_0.png")
    res = model_from_masks(read_masks(tmp_path / "m"), focal_px=300.0)
    assert [p.kind.value for p in res.graph.parts] == ["cuboid"]
    assert any("no visible profile" in w for w in res.warnings)
    assert mask_iou(model_silhouette(res.graph), body) >= 0.9


def test_a_part_outside_the_rules_is_dropped_not_the_model(tmp_path):
    # If one fitted part breaks the graph's rules (here: a radius shrunk below the floor),
    # the model keeps the other parts and says what was dropped.
    from dataclasses import replace

    from autosweep_cad.graph import Circle

    def shrink_second(part):
        return replace(part, profile=Circle(1e-6)) if part.name == "body_1" else part

    _two_cups(tmp_path / "m", swap=False)
    res = model_from_masks(read_masks(tmp_path / "m"), focal_px=400, options=ModelingOptions(review=shrink_second))
    assert [p.name for p in res.graph.parts] == ["body_0"]
    assert any(w.startswith("body_1: dropped") for w in res.warnings)


@pytest.mark.parametrize("seed", [0, 3])
def test_table_legs_stand_under_the_top(tmp_path, seed):
    # A table's legs have no visible profile. Lifted like a mug's handle (onto the plane
    # through the top's axis) they all land in one plane; as legs they stand on the top's
    # underside, parallel to its axis, each at its own corner, ending on one floor.
    from autosweep_cad.graph import CurveKind
    from autosweep_cad.pipeline.evaluate import chamfer_error

    d = _scene(tmp_path, "table", seed)
    truth, pts = _truth_and_surface(d)

    def fit(options: ModelingOptions = ModelingOptions()):
        res = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx, options=options)
        return res.graph, chamfer_error(res.graph, pts, np.random.default_rng(0))

    graph, as_legs = fit()
    legs = [p for p in graph.parts if p.name.startswith("leg_")]
    assert len(legs) == 4 and all(p.trajectory.curve is CurveKind.LINE and p.parent == "box_0" for p in legs)
    _, as_handles = fit(ModelingOptions(legs=False))
    assert as_legs < 0.02 and as_legs < 0.5 * as_handles


@pytest.mark.parametrize("seed", [1, 3])
def test_a_shade_without_its_rim_carries_the_base_axis_on(tmp_path, seed):
    # A lamp whose shade shows no rim (a network often misses a thin one): the shade is
    # a wide profile-less body centred on the base's axis. It is modeled as that axis
    # carried on past the stem, not as a handle lifted along its skeleton.
    from autosweep_cad.graph import CurveKind
    from autosweep_cad.pipeline.evaluate import chamfer_error

    d = _scene(tmp_path, "lamp", seed)
    meta = json.loads((d / "scene.json").read_text())
    for e in meta["instances"]:
        if e["file"] and e["part"] == "shade_0" and e["class"].endswith("_profile"):
            (d / e["file"]).unlink()
    truth, pts = _truth_and_surface(d)
    masks = read_masks(d / "masks")

    def fit(options: ModelingOptions = ModelingOptions()):
        res = model_from_masks(masks, focal_px=truth.camera.fx, options=options)
        return (
            res.graph,
            mask_iou(model_silhouette(res.graph), _union(masks)),
            chamfer_error(res.graph, pts, np.random.default_rng(0)),
        )

    graph, iou, err = fit()
    shade = max((p for p in graph.parts if p.parent is not None), key=lambda p: max(p.scales) * p.profile.radius)
    assert shade.name.startswith("leg_") and shade.trajectory.curve is CurveKind.LINE
    _, iou_handle, err_handle = fit(ModelingOptions(coaxial_carry=False))
    # (+0.05: a handle's plane chosen from its silhouette, not always the facing one,
    # lifts the rimless shade of seed 3 to 0.85, 0.09 under the carried axis's 0.94)
    assert iou >= 0.88 and iou >= iou_handle + 0.05 and err <= 1.1 * err_handle


def test_a_squat_body_with_nothing_to_hang_from_is_modeled_about_its_mirror_line(tmp_path):
    # The same lamp with its stem hidden under the shade: the shade, rimless, touches
    # nothing fitted. Its skeleton runs across it (it is wider than tall), so it used to be
    # dropped; its axis is the line it is mirrored about.
    from recognition.modeling.side_view import mirror_axis

    d = _scene(tmp_path, "lamp", 2)
    meta = json.loads((d / "scene.json").read_text())
    for e in meta["instances"]:
        if e["file"] and e["part"] == "shade_0" and e["class"].endswith("_profile"):
            (d / e["file"]).unlink()
    masks = read_masks(d / "masks")
    res = model_from_masks(masks, focal_px=load_graph(d / "parts.json").camera.fx)
    assert not any("skipped" in w for w in res.warnings)
    assert mask_iou(model_silhouette(res.graph), _union(masks)) >= 0.9
    # A trapezoid wider than tall (a shade seen level) is mirrored about its vertical only.
    img = Image.new("L", (200, 160), 0)
    ImageDraw.Draw(img).polygon([(70, 30), (130, 30), (170, 120), (30, 120)], fill=255)
    ends = mirror_axis(np.asarray(img) > 0)
    assert ends is not None and abs(ends[0][0] - ends[-1][0]) < 1.0 and abs(ends[-1][1] - ends[0][1]) > 80
    img = Image.new("L", (200, 160), 0)
    ImageDraw.Draw(img).polygon([(30, 30), (170, 50), (120, 140), (40, 100)], fill=255)  # no mirror line
    assert mirror_axis(np.asarray(img) > 0) is None


def test_bent_bar_without_profile_is_swept_not_boxed(tmp_path):
    # A bent bar seen from the side shows no end face. The classifier calls it curved,
    # so it is swept along its skeleton with square sections instead of being boxed.
    from autosweep_cad.graph import CurveKind
    from autosweep_cad.pipeline.run import trajectory_classifier

    d = _scene(tmp_path, "bent_bar", 3)
    masks = read_masks(d / "masks")
    assert not masks.profiles
    res = model_from_masks(masks, focal_px=load_graph(d / "parts.json").camera.fx, classifier=trajectory_classifier())
    (part,) = res.graph.parts
    assert part.kind.value == "cuboid" and part.trajectory.curve is CurveKind.SPLINE
    assert any("bent bar" in w for w in res.warnings)
    assert mask_iou(model_silhouette(res.graph), _union(masks)) >= 0.85


def test_lifting_onto_a_plane_the_rays_graze_is_refused():
    from autosweep_cad.graph.camera import Intrinsics
    from recognition.modeling.planes import lift

    k = Intrinsics.square(300.0, 256, 256)
    path2 = np.array([[128.0, 128.0], [140.0, 100.0], [160.0, 80.0]])
    start = np.array([0.0, 0.0, 100.0])
    assert lift(path2, start, np.array([0.0, 0.0, 1.0]), k) is not None  # facing the camera
    assert lift(path2, start, np.array([1.0, 0.0, 0.0]), k) is None  # contains the centre ray


def test_curved_axis_plane_is_found_not_assumed(tmp_path):
    # A horn bends in a vertical plane at a random azimuth. Lifting its skeleton onto the
    # camera-facing plane (the paper's choice) puts its far end at the wrong depth; the
    # plane whose lift gives the steadiest section sizes is nearer the truth here. (One
    # scene as a regression floor: the benchmark reports the spread over many.)
    from autosweep_cad.pipeline.evaluate import chamfer_error
    from autosweep_cad.pipeline.run import trajectory_classifier

    d = _scene(tmp_path, "horn", 1)
    truth, pts = _truth_and_surface(d)

    def error(options: ModelingOptions = ModelingOptions()) -> float:
        res = model_from_masks(
            read_masks(d / "masks"), focal_px=truth.camera.fx, classifier=trajectory_classifier(), options=options
        )
        return chamfer_error(res.graph, pts, np.random.default_rng(0))

    searched = error()
    facing = error(ModelingOptions(plane_search=False))
    assert searched < 0.05 and searched < 0.6 * facing


@pytest.mark.parametrize("seed", [6, 7])
def test_a_lamp_is_modeled_as_one_coaxial_stack(tmp_path, seed):
    # The base and the shade are each fitted with their profile at its own scale, and
    # placing them by where their masks touch puts the shade at the depth of the stem's
    # visible end. Their projected axes lie on one line, so the shade is placed on the
    # base's axis instead, snapped onto one line with it and recorded as coaxial,
    # anchored at the base.
    from autosweep_cad.graph import RelationKind
    from autosweep_cad.pipeline.evaluate import chamfer_error

    d = _scene(tmp_path, "lamp", seed)
    truth, pts = _truth_and_surface(d)
    masks = read_masks(d / "masks")

    def fit(options: ModelingOptions = ModelingOptions()):
        res = model_from_masks(masks, focal_px=truth.camera.fx, options=options)
        return res.graph, chamfer_error(res.graph, pts, np.random.default_rng(0))

    graph, err = fit()
    (rel,) = graph.relations
    assert rel.kind is RelationKind.COAXIAL and len(rel.parts) == 3
    anchor = graph.part(rel.parts[0])
    assert anchor.parent is None and min(p[2] for p in anchor.trajectory.points) == pytest.approx(0.0, abs=1e-6)
    for name in rel.parts:  # the stack stands upright in the world frame
        p = np.array(graph.part(name).trajectory.points)
        assert np.abs(p[:, :2] - anchor.trajectory.points[0][:2]).max() < 1e-6, name
    loose, err_loose = fit(ModelingOptions(coaxial=False))
    assert loose.relations == ()
    assert err <= 0.01 and err < 0.75 * err_loose


@pytest.mark.parametrize("seed", [2, 10, 11])
def test_a_handle_in_front_of_its_mug_lies_in_its_true_plane(tmp_path, seed):
    # Seen in front of its body, a handle's ends meet the body inside the body's outline;
    # lifted onto the plane that faces the camera they would sit inside the body. The plane
    # is turned about the body's axis until they lie on its surface (within 20 degrees of
    # the true plane here, where the facing plane is 39-77 degrees off), and the handle
    # stays attached. Seed 2's plane is 16.7 degrees off since the body behind its handle
    # is measured across it (the body wider, nearer the truth: 3D error 3.2% -> 1.7%);
    # it was under 15 against the narrower body.
    from autosweep_cad.graph.camera import world_to_camera
    from tests.helpers import angle_deg, camera_normal

    d = _scene(tmp_path, "mug", seed)
    truth = load_graph(d / "parts.json")
    graph = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph

    (true_handle,) = [p for p in truth.parts if p.parent is not None]
    (handle,) = [p for p in graph.parts if p.name.startswith("handle_")]
    assert angle_deg(camera_normal(truth, true_handle), camera_normal(graph, handle)) <= 20.0
    body = graph.part(handle.parent)
    ends = world_to_camera(np.array(handle.trajectory.points)[[0, -1]], np.eye(4))
    (b0, b1) = np.array(body.trajectory.points)[[0, -1]]
    axis = (b1 - b0) / np.linalg.norm(b1 - b0)
    r = body.profile.radius * max(body.scales)
    gaps = sorted(float(np.linalg.norm((e - b0) - ((e - b0) @ axis) * axis)) / r for e in ends)
    assert gaps[0] <= 1.1 and gaps[1] <= 1.25  # touching at one end, and near at the other


@pytest.mark.parametrize("seed", [2, 7])
def test_a_curved_axis_is_recentred_in_its_mask(tmp_path, seed):
    # The lifted skeleton is the silhouette's medial axis, not the projected axis; a
    # horn's flare pulls the two apart. Moving each frame to the middle of the mask
    # across the axis (in the axis plane), smoothing and iterating with the sizes
    # explains the silhouette better and the 3D shape no worse.
    from autosweep_cad.pipeline.evaluate import chamfer_error

    d = _scene(tmp_path, "horn", seed)
    truth, pts = _truth_and_surface(d)
    masks = read_masks(d / "masks")

    def fit(options: ModelingOptions = ModelingOptions()):
        g = model_from_masks(masks, focal_px=truth.camera.fx, options=options).graph
        return mask_iou(model_silhouette(g), _union(masks)), chamfer_error(g, pts, np.random.default_rng(0))

    (iou, err), (iou_plain, err_plain) = fit(), fit(ModelingOptions(recentre=False))
    assert iou >= 0.9 and iou >= iou_plain + 0.015 and err <= 1.01 * err_plain


def test_a_mask_whose_pieces_touch_at_a_corner_is_one_region(tmp_path):
    """Regions are 8-connected for every writer and reader of masks: the segmenter keeps
    an instance's largest 8-connected piece, so a folder `run` wrote reads back (two
    squares meeting at one corner were two regions to the reader before, and refused)."""
    from recognition.masks import largest_piece

    mask = np.zeros((200, 320), dtype=bool)
    mask[40:80, 40:80] = True
    mask[80:120, 80:120] = True  # touches the first at the corner (79, 79)-(80, 80) only
    folder = tmp_path / "m"
    folder.mkdir()
    Image.fromarray(mask.astype(np.uint8) * 255).save(folder / "cylinder_body_0.png")
    (read,) = read_masks(folder).instances
    assert (read.mask == mask).all() and (largest_piece(mask) == mask).all()
