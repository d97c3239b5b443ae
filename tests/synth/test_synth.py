"""The synthetic data engine: ground truth that agrees with itself, determinism, resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.graph import load_graph
from autosweep_cad.graph.camera import Intrinsics, world_to_camera
from autosweep_cad.pipeline.preview import graph_mesh
from autosweep_cad.solids.build import build_model
from recognition.metrics import mask_iou
from recognition.raster import rasterize
from recognition.synth.engine import SynthConfig, generate, write_scene
from recognition.synth.families import FAMILIES, draw_object

SIZE = 128


def _scene(tmp_path: Path, family: str, clutter: bool, index: int = 0) -> Path:
    cfg = SynthConfig(count=1, seed=11, size=SIZE, families=(family,), clutter=clutter)
    write_scene(cfg, index, tmp_path)
    return tmp_path / f"scene_{index:06d}"


def _masks(scene_dir: Path) -> tuple[dict, dict[str, np.ndarray]]:
    meta = json.loads((scene_dir / "scene.json").read_text())
    masks = {e["file"]: np.asarray(Image.open(scene_dir / e["file"])) >= 128 for e in meta["instances"] if e["file"]}
    return meta, masks


def _project_graph(scene_dir: Path) -> tuple[tuple[str, ...], np.ndarray]:
    """Re-project the stored part graph through its stored camera: a part index map."""
    g = load_graph(scene_dir / "parts.json")
    mesh = graph_mesh(g)
    cam = g.camera
    k = Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    r = rasterize(world_to_camera(mesh.vertices, cam.world_from_camera), mesh.faces, k)
    return g.names, np.where(r.hit, mesh.part_of_face[np.maximum(r.face, 0)], -1)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_ground_truth_is_self_consistent(family, tmp_path):
    d = _scene(tmp_path, family, clutter=False)
    meta, masks = _masks(d)
    names, projected = _project_graph(d)
    gt = np.load(d / "gt.npz")
    k = Intrinsics(
        SIZE, SIZE, *[json.loads((d / "parts.json").read_text())["camera"][x] for x in ("fx", "fy", "cx", "cy")]
    )
    r = rasterize(gt["vertices"], gt["faces"], k)
    mesh_part_map = np.where(r.hit, gt["face_part"][np.maximum(r.face, 0)], -1)
    bodies = [e for e in meta["instances"] if e["file"] and e["class"].endswith("_body")]
    assert bodies, "every scene shows at least one body"
    for e in bodies:
        i = names.index(e["part"])
        # The part graph through its camera, and the stored camera-frame mesh, both
        # reproduce the body mask.
        assert mask_iou(masks[e["file"]], projected == i) >= 0.99, e
        assert mask_iou(masks[e["file"]], mesh_part_map == i) >= 0.99, e
    for e in meta["instances"]:
        if e["file"] and e["class"].endswith("_profile"):
            body = next(b for b in bodies if b["part"] == e["part"])
            assert (masks[e["file"]] & ~masks[body["file"]]).sum() == 0, "profile inside its body"
    # Depth is where the object is, and only there.
    assert ((gt["depth"] > 0) == (gt["part"] >= 0)).all()
    # The true graph builds to valid solids.
    model = build_model(load_graph(d / "parts.json"))
    assert all(bp.solid.is_valid for bp in model.parts)


def test_masks_with_clutter_stay_inside_the_projection(tmp_path):
    for i, family in enumerate(["mug", "box", "vase", "table"]):
        d = _scene(tmp_path, family, clutter=True, index=i)
        meta, masks = _masks(d)
        names, projected = _project_graph(d)
        for e in meta["instances"]:
            if e["file"] and e["class"].endswith("_body"):
                m = masks[e["file"]]
                assert (m & (projected != names.index(e["part"]))).sum() == 0


def test_profile_numbers_do_not_reveal_the_pairing(tmp_path):
    # Over a few multi-part scenes, profile k does not simply belong to body k.
    matches = total = 0
    for i in range(6):
        d = _scene(tmp_path, "stacked", clutter=False, index=i)
        meta, _ = _masks(d)
        body_no = {e["part"]: e["file"] for e in meta["instances"] if e["file"] and e["class"].endswith("body")}
        for e in meta["instances"]:
            if e["file"] and e["class"].endswith("profile") and e["part"] in body_no:
                total += 1
                matches += e["file"].rsplit("_", 1)[1] == body_no[e["part"]].rsplit("_", 1)[1]
    assert total >= 6 and matches < total


def test_scenes_are_deterministic_and_resume(tmp_path):
    cfg = SynthConfig(count=3, seed=5, size=64, workers=1)
    generate(cfg, tmp_path / "a", progress=False)
    generate(cfg, tmp_path / "b", progress=False)
    for name in ("scene_000000", "scene_000002"):
        for f in ("image.jpg", "parts.json", "edges.png"):
            assert (tmp_path / "a" / name / f).read_bytes() == (tmp_path / "b" / name / f).read_bytes()
    # Resume: a kept scene is not rewritten, a missing one is made again, identically.
    kept = (tmp_path / "a" / "scene_000000" / "image.jpg").stat().st_mtime_ns
    before = (tmp_path / "a" / "scene_000001" / "image.jpg").read_bytes()
    import shutil

    shutil.rmtree(tmp_path / "a" / "scene_000001")
    generate(cfg, tmp_path / "a", progress=False)
    assert (tmp_path / "a" / "scene_000000" / "image.jpg").stat().st_mtime_ns == kept
    assert (tmp_path / "a" / "scene_000001" / "image.jpg").read_bytes() == before
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert index["count"] == 3 and index["scenes"][1] == "scene_000001"


def test_parallel_workers_make_the_same_set(tmp_path):
    one = SynthConfig(count=4, seed=9, size=64, workers=1)
    two = SynthConfig(count=4, seed=9, size=64, workers=2)
    generate(one, tmp_path / "one", progress=False)
    generate(two, tmp_path / "two", progress=False)
    for i in range(4):
        a = (tmp_path / "one" / f"scene_{i:06d}" / "image.jpg").read_bytes()
        b = (tmp_path / "two" / f"scene_{i:06d}" / "image.jpg").read_bytes()
        assert a == b


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_family_draws_valid_varied_objects(family):
    rng = np.random.default_rng(3)
    graphs = [draw_object(rng, family) for _ in range(3)]
    assert len({g.to_json() for g in graphs}) == 3
    for g in graphs:
        for p in g.parts:
            assert min(p.scales) > 0
            assert min(pt[2] for pt in p.trajectory.points) >= -1e-9, "objects stand on the XY plane"


def test_bad_config_is_refused():
    from autosweep_cad.errors import BadInputError

    with pytest.raises(BadInputError, match="unknown family 'spaceship'"):
        SynthConfig(count=1, families=("spaceship",)).check()
    with pytest.raises(BadInputError, match="N: must be at least 1"):
        SynthConfig(count=0).check()


def _busy(seed: int, size: int = SIZE):
    from recognition.synth.scene import make_scene

    return make_scene(seed, size, None, busy=True)


def test_busy_scenes_annotate_a_second_object_clear_of_the_first(tmp_path):
    from scipy.spatial import cKDTree

    from autosweep_cad.graph.tube import mesh_part

    cfg = SynthConfig(count=1, seed=0, size=SIZE, busy=True, clutter=False)
    seen = 0
    for index in range(40):
        from recognition.synth.engine import scene_seed

        scene = _busy(scene_seed(cfg.seed, index))
        others = [p for p in scene.graph.parts if p.name.startswith("other_")]
        if not others or scene.style != "photo":
            continue
        write_scene(cfg, index, tmp_path)
        d = tmp_path / f"scene_{index:06d}"
        meta, masks = _masks(d)
        names, projected = _project_graph(d)
        # Every visible body of either object is annotated, and the stored graph
        # reproduces its mask.
        for e in meta["instances"]:
            if e["file"] and e["class"].endswith("_body"):
                assert mask_iou(masks[e["file"]], projected == names.index(e["part"])) >= 0.99, e
        first = np.concatenate([mesh_part(p).vertices for p in scene.graph.parts if not p.name.startswith("other_")])
        second = np.concatenate([mesh_part(p).vertices for p in others])
        assert cKDTree(first).query(second)[0].min() > 1.0, "the objects do not touch"
        assert all(p.parent is None or p.parent.startswith("other_") for p in others)
        seen += any(e["file"] and e["part"].startswith("other_") for e in meta["instances"])
        if seen >= 2:
            break
    assert seen >= 2, "busy scenes show a second object"


def test_busy_close_ups_run_off_the_frame():
    from recognition.synth.scene import render_scene

    cut = 0
    for seed in range(30):
        scene = _busy(1000 + seed)
        if scene.view["fill"] <= 1.3:
            continue
        part = render_scene(scene).part
        edge = np.concatenate([part[0], part[-1], part[:, 0], part[:, -1]])
        cut += bool((edge >= 0).any())
    assert cut >= 3


def test_busy_choices_leave_the_plain_scene_as_it_was():
    # busy draws from its own stream: a busy scene that got neither a close-up nor a
    # second object is the plain scene, pixel for pixel.
    from recognition.synth.scene import make_scene, render_scene

    for seed in range(40):
        busy, plain = _busy(seed), make_scene(seed, SIZE, None)
        if len(busy.graph.parts) == len(plain.graph.parts) and busy.view == plain.view:
            assert np.array_equal(render_scene(busy).image, render_scene(plain).image)
            return
    raise AssertionError("no busy scene without extras in 40 seeds")


def test_a_set_folder_is_not_resumed_with_other_settings(tmp_path):
    from autosweep_cad.errors import BadInputError

    generate(SynthConfig(count=1, seed=5, size=64, workers=1), tmp_path, progress=False)
    with pytest.raises(BadInputError, match="other settings"):
        generate(SynthConfig(count=2, seed=5, size=64, workers=1, busy=True), tmp_path, progress=False)
    generate(SynthConfig(count=2, seed=5, size=64, workers=1), tmp_path, progress=False)  # more of the same: fine
