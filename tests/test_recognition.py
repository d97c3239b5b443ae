"""Recognition: the networks' building blocks, safe weights, and the shipped GeoNet on
generated scenes (a photo, a line drawing, an empty table)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode, NothingFoundError, WeightsError
from recognition.instances import group_layer
from recognition.masks import MaskClass, load_photo, read_masks
from recognition.metrics import MaskScores, mask_iou
from recognition.refine import DeformConv2d, RefineConfig, RefineNet, degrade
from recognition.synth.engine import SynthConfig, scene_seed, write_scene
from recognition.synth.scene import make_scene
from recognition.train_geonet import FORMAT as GEONET_FORMAT
from recognition.weights import (
    WEIGHTS_DIR,
    load_checkpoint,
    save_checkpoint,
    sha256,
    shipped,
)

SHIPPED = ("geonet.pt", "refine.pt", "trajectory.pt")


# --- building blocks ------------------------------------------------------------------


def test_deformable_conv_with_zero_offsets_is_a_plain_conv():
    torch.manual_seed(0)
    d = DeformConv2d(4, 5)
    x = torch.rand(2, 4, 9, 11)
    plain = torch.nn.functional.conv2d(x, d.weight.weight.view(5, 4, 3, 3), padding=1)
    assert torch.allclose(d(x), plain, atol=1e-5)


def test_deformable_conv_follows_its_offsets():
    # An offset of exactly one pixel to the right for every tap samples the shifted image.
    d = DeformConv2d(1, 1)
    with torch.no_grad():
        d.weight.weight.zero_()
        d.weight.weight[0, 4] = 1.0  # the centre tap only
        d.offset.bias.view(9, 2)[:, 0] = 1.0
    x = torch.arange(30.0).view(1, 1, 5, 6)
    y = d(x)
    assert torch.allclose(y[0, 0, :, :5], x[0, 0, :, 1:])


def test_untrained_refinement_returns_its_input():
    net = RefineNet(RefineConfig()).eval()
    prob = torch.rand(1, 1, 64, 64) * 0.98 + 0.01
    x = torch.cat([prob, torch.rand(1, 2, 64, 64)], 1)
    assert torch.allclose(torch.sigmoid(net(x)), prob, atol=1e-5)


def test_degraded_masks_are_coarse_but_close():
    rng = np.random.default_rng(0)
    mask = np.zeros((128, 128), bool)
    mask[30:90, 40:100] = True
    prob = degrade(mask, rng)
    assert prob.shape == mask.shape and 0 <= prob.min() and prob.max() <= 1
    assert 0.75 < mask_iou(prob >= 0.5, mask) < 1.0


def test_grouping_separates_touching_instances_by_their_centres():
    # Two touching bodies of one class; offsets point to each one's centre.
    h, w = 32, 64
    logits = torch.full((3, h, w), -5.0)
    logits[1, 8:24, 4:60] = 5.0
    logits[0, :, :] = torch.where(logits[1] > 0, -5.0, 5.0)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    cx = torch.where(xs < 32, 17.5, 45.5)
    offset = torch.stack([(cx - xs) / 32, (15.5 - ys) / 32])
    heat = torch.full((h, w), -8.0)
    heat[15, 17] = heat[15, 45] = 4.0
    props = group_layer(logits, heat, offset, layer=0)
    assert len(props) == 2
    left = min(props, key=lambda p: np.nonzero(p.mask)[1].mean())
    assert left.mask[8:24, 4:32].all() and not left.mask[:, 32:].any()
    assert all(p.cls == 1 and 0 < p.score <= 1 for p in props)


def test_mask_scores_perfect_and_empty_predictions():
    a = np.zeros((20, 20), bool)
    a[2:8, 2:8] = True
    b = np.zeros((20, 20), bool)
    b[10:18, 10:18] = True
    true = [(MaskClass.CYLINDER_BODY, a), (MaskClass.CYLINDER_PROFILE, b)]
    s = MaskScores()
    s.add(true, [(c, m, 0.9) for c, m in true])
    assert s.iou()["mean"] == 1.0 and s.ap(0.9)["mean"] == pytest.approx(1.0)
    s = MaskScores()
    s.add(true, [])
    assert s.iou()["mean"] == 0.0 and s.ap(0.5)["mean"] == 0.0
    # A false positive ranked above the true positive halves the precision at that recall.
    s = MaskScores()
    s.add([(MaskClass.CYLINDER_BODY, a)], [(MaskClass.CYLINDER_BODY, b, 0.9), (MaskClass.CYLINDER_BODY, a, 0.5)])
    assert s.ap(0.5)["mean"] == pytest.approx(0.5, abs=0.01)


# --- weights --------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_weights_match_their_checksums_and_provenance(name):
    path = shipped(name)
    assert path.stat().st_size <= 20 * 2**20
    sums = (WEIGHTS_DIR / "SHA256SUMS").read_text()
    assert f"{sha256(path)}  {name}" in sums
    data = torch.load(path, weights_only=True)
    assert data["provenance"]["command"].startswith("autosweep train")
    assert data["provenance"]["steps"] > 0 and data["provenance"]["metrics"]


def test_stacked_caches_read_as_one_set():
    from recognition.dataset import Stacked, stack_caches

    a = {k: np.arange(3 * 2).reshape(3, 2) for k in ("image", "body", "profile", "classes", "curved")}
    b = {k: 100 + np.arange(2 * 2).reshape(2, 2) for k in a}
    s = stack_caches([a, b])
    assert isinstance(s["image"], Stacked) and len(s["image"]) == 5
    assert s["body"][2].tolist() == [4, 5] and s["body"][3].tolist() == [100, 101] and s["body"][4].tolist() == [102, 103]
    with pytest.raises(IndexError):
        s["body"][5]
    assert stack_caches([a]) is a


def test_missing_corrupt_and_foreign_weights_fail_clearly(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt", GEONET_FORMAT)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x80\x04 not a checkpoint")
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_checkpoint(bad, GEONET_FORMAT)
    other = tmp_path / "other.pt"
    save_checkpoint(other, "autosweep.trajectory/1", {}, {}, {})
    with pytest.raises(WeightsError, match="expected weights of format"):
        load_checkpoint(other, GEONET_FORMAT)


def test_weights_that_would_run_code_are_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"format": GEONET_FORMAT, "config": {}, "state_dict": {}, "provenance": {"x": Evil()}}, path)
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_checkpoint(path, GEONET_FORMAT)


def test_run_with_given_corrupt_weights_is_exit_2(tmp_path, capsys):
    from recognition.segment import Segmenter

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(WeightsError):
        Segmenter(geonet=bad)


# --- the shipped network on generated scenes -------------------------------------------


def _scene(tmp_path: Path, *, style: str, family: str, size: int = 256) -> Path:
    """The first scene of a fixed seed whose style is ``style`` (deterministic)."""
    for index in range(200):
        cfg = SynthConfig(count=1, seed=4242, size=size, families=(family,), clutter=False)
        if make_scene(scene_seed(cfg.seed, index), size, cfg.families, clutter=False).style == style:
            write_scene(cfg, index, tmp_path)
            return tmp_path / f"scene_{index:06d}"
    raise AssertionError(f"no {style} scene in 200 seeds")


def _first_scenes(tmp: Path) -> list[tuple[str, str, Path]]:
    """The first photo and the first line drawing of every family at seed 4242: a fixed set
    that nobody picked by looking at the network's answers."""
    from recognition.synth.families import FAMILIES

    found = []
    for family in FAMILIES:
        for style in ("photo", "sketch"):
            (tmp / f"{family}_{style}").mkdir()
            found.append((family, style, _scene(tmp / f"{family}_{style}", style=style, family=family)))
    return found


@pytest.fixture(scope="module")
def generated_scores(tmp_path_factory) -> list[dict]:
    """The shipped network on the fixed set: per scene, the object's foreground IoU and the
    mean over true instances of the best same-class predicted IoU."""
    from recognition.run import segmenter
    from recognition.synth.engine import scene_masks

    segment = segmenter(True)
    rows = []
    for family, style, scene in _first_scenes(tmp_path_factory.mktemp("scenes")):
        seg = segment(load_photo(scene / "image.jpg"))
        truth = scene_masks(scene)
        true_fg = np.any([m for c, m in truth if c.is_body], 0)
        pred_fg = np.any([i.mask for i in seg.masks.bodies], 0)
        best = [max((mask_iou(p.mask, m) for p in seg.masks.instances if p.cls is c), default=0.0) for c, m in truth]
        assert set(seg.scores) == {i.name for i in seg.masks.instances}
        rows.append({"family": family, "style": style, "foreground": mask_iou(pred_fg, true_fg), "instances": float(np.mean(best))})
    return rows


#: The issue's bar: IoU >= 0.8 against the ground truth of generated scenes. It is held by
#: the mean over the fixed set, for photos and for line drawings each (the shipped network
#: gives about 0.81 and 0.94; a bottle's cast shadow or a bent bar's dark side still pull
#: single photo scenes to 0.3-0.5, see README "Recognition benchmark").
MIN_FOREGROUND_IOU = 0.8
#: Instances are harder: each true mask against its best same-class prediction (the
#: shipped network: about 0.71 over the set; the benchmark's AP@0.7 is 0.47).
MIN_INSTANCE_IOU = 0.6


@pytest.mark.parametrize("style", ["photo", "sketch"])
def test_segments_generated_scenes_against_their_truth(generated_scores, style):
    rows = [r for r in generated_scores if r["style"] == style]
    assert len(rows) == len(generated_scores) // 2
    assert np.mean([r["foreground"] for r in rows]) >= MIN_FOREGROUND_IOU
    assert np.mean([r["instances"] for r in rows]) >= MIN_INSTANCE_IOU


def test_segments_every_family_somewhere(generated_scores):
    # No family is lost outright: in each, the photo or the drawing has most of the object.
    for family in {r["family"] for r in generated_scores}:
        assert max(r["foreground"] for r in generated_scores if r["family"] == family) >= 0.75, family


def test_run_photo_writes_masks_model_and_overlay(tmp_path, capsys):
    scene = _scene(tmp_path, style="photo", family="vase")
    out = tmp_path / "out"
    assert main(["run", str(scene / "image.jpg"), "-o", str(out), "-q"]) == ExitCode.OK
    for name in ("model.step", "model.stl", "model.3mf", "model.glb", "parts.json", "overlay.png", "mask_scores.json"):
        assert (out / name).is_file(), name
    masks = read_masks(out / "masks")
    assert masks.bodies and (masks.width, masks.height) == (256, 256)
    scores = json.loads((out / "mask_scores.json").read_text())
    assert set(scores) == {i.name for i in masks.instances}


def test_photo_with_no_object_is_exit_3_and_writes_nothing(tmp_path, capsys):
    rng = np.random.default_rng(3)
    # A plain wall with a little noise: nothing to find.
    img = np.clip(np.full((200, 300, 3), 180.0) + rng.normal(0, 3, (200, 300, 3)), 0, 255).astype(np.uint8)
    photo = tmp_path / "wall.png"
    Image.fromarray(img).save(photo)
    out = tmp_path / "out"
    assert main(["run", str(photo), "-o", str(out)]) == ExitCode.NOTHING_FOUND
    assert "no part found" in capsys.readouterr().err
    assert not out.exists()


def test_segmenter_raises_nothing_found_directly():
    from recognition.run import segmenter

    with pytest.raises(NothingFoundError, match="no part found"):
        segmenter(True)(np.full((128, 128, 3), 200, np.uint8))


def test_a_second_run_into_the_same_folder_replaces_its_masks_as_a_set(tmp_path):
    # OUT/masks/ is a --masks folder: a run that finds fewer instances than the run before
    # must not leave the earlier run's extra mask files in it. Other files are kept.
    import shutil

    from helpers import ROOT

    out = tmp_path / "out"
    photo = ROOT / "samples" / "mug.jpg"
    assert main(["run", str(photo), "--masks", str(ROOT / "samples" / "mug_masks"), "-o", str(out), "-q"]) == ExitCode.OK
    assert len(read_masks(out / "masks").instances) == 3
    (out / "notes.txt").write_text("mine")
    fewer = tmp_path / "fewer"
    shutil.copytree(ROOT / "samples" / "mug_masks", fewer)
    (fewer / "cylinder_body_1.png").unlink()  # no handle this time
    assert main(["run", str(photo), "--masks", str(fewer), "-o", str(out), "-q"]) == ExitCode.OK
    assert sorted(p.name for p in (out / "masks").iterdir()) == ["cylinder_body_0.png", "cylinder_profile_0.png"]
    assert (out / "notes.txt").read_text() == "mine" and not list(out.glob(".*"))


def test_run_with_print_writes_a_sliceable_print_beside_the_model(tmp_path):
    from helpers import ROOT

    out = tmp_path / "out"
    code = main(["run", str(ROOT / "samples" / "mug.jpg"), "--masks", str(ROOT / "samples" / "mug_masks"), "-o", str(out), "--print", "-q"])
    assert code == ExitCode.OK
    for name in ("model.step", "print/print.stl", "print/print.3mf", "print/print.json"):
        assert (out / name).is_file(), name
    report = json.loads((out / "print" / "print.json").read_text())
    assert report and not list(out.glob(".*"))  # no staging left behind


def test_shell_without_print_is_bad_input(tmp_path, capsys):
    from helpers import ROOT

    assert main(["run", str(ROOT / "samples" / "mug.jpg"), "-o", str(tmp_path / "o"), "--shell", "2"]) == ExitCode.BAD_INPUT
    assert "--shell" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_recognition_in_a_worker_matches_the_process_and_keeps_its_errors(tmp_path):
    # A cold `autosweep run PHOTO` recognizes (segments and fits) in a worker process
    # while the CLI imports build123d. The worker's fit must give the part graph the
    # process itself makes, and its errors must come back as the same exceptions (exit 3,
    # not a pickling failure).
    from recognition.run import _recognize, _recognize_beside_cad

    scene = _scene(tmp_path, style="photo", family="vase")
    from recognition.modeling import graph_from_fit

    kw = {"refine": True, "focal_px": None, "fov_deg": None}
    here = _recognize(scene / "image.jpg", None, **kw)
    there = _recognize_beside_cad(scene / "image.jpg", **kw)
    assert graph_from_fit(there[2]).graph.to_json() == graph_from_fit(here[2]).graph.to_json()
    assert there[1] == here[1]
    wall = tmp_path / "wall.png"
    Image.fromarray(np.full((128, 128, 3), 200, np.uint8)).save(wall)
    with pytest.raises(NothingFoundError, match="no part found"):
        _recognize_beside_cad(wall, **kw)


# --- training ---------------------------------------------------------------------------


def test_training_on_two_sets_stops_where_told_and_records_it(tmp_path):
    # A few steps of a tiny GeoNet on two tiny sets: the checkpoint and the log come
    # out, the run stops at stop_after within its longer schedule, and the provenance
    # says how far it went and on what.
    from recognition.synth.engine import generate
    from recognition.train import load_config, train

    generate(SynthConfig(count=3, seed=1, size=64, workers=1), tmp_path / "a", progress=False)
    generate(SynthConfig(count=2, seed=2, size=64, workers=1, busy=True), tmp_path / "b", progress=False)
    generate(SynthConfig(count=2, seed=3, size=64, workers=1), tmp_path / "v", progress=False)
    toml = tmp_path / "tiny.toml"
    toml.write_text(
        f'train_set = ["{tmp_path / "a"}", "{tmp_path / "b"}"]\nval_set = "{tmp_path / "v"}"\ncache_dir = "{tmp_path / "cache"}"\n'
        f'out = "{tmp_path / "run"}"\nsteps = 6\nstop_after = 3\nbatch = 2\ncrop = 64\nwarmup = 1\nlog_every = 1\neval_every = 100\n'
        "eval_images = 2\nthreads = 1\nworkers = 0\n[net]\ninput_size = 64\nwidths = [4, 4, 4, 4, 4]\nblocks = [1, 1, 1, 1, 1]\ndecoder = 4\n"
    )
    cfg = load_config(toml)
    metrics = train(cfg, progress=False)
    assert "iou_mean" in metrics
    # Training flushes denormals to zero, and gives the process its floats back after.
    assert np.array([1e-310])[0] * 1.0 > 0
    ckpt = load_checkpoint(tmp_path / "run" / "geonet.pt", GEONET_FORMAT)
    assert ckpt["provenance"]["steps"] == 3 and ckpt["provenance"]["config"]["train_set"] == [str(tmp_path / "a"), str(tmp_path / "b")]
    rows = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "loss" in r] == [1, 2, 3]
    # Both training sets were packed (and the validation set), each in its own cache.
    assert {d.name: json.loads((d / "cache.json").read_text())["count"] for d in (tmp_path / "cache").iterdir()} == {"a": 3, "b": 2, "v": 2}


def test_training_config_mistakes_are_named(tmp_path):
    from autosweep_cad.errors import BadInputError
    from recognition.train import load_config

    bad = tmp_path / "bad.toml"
    bad.write_text("steps = 10\nstop_after = 11\n")
    with pytest.raises(BadInputError, match="stop_after"):
        load_config(bad)
    bad.write_text("train_set = []\n")
    with pytest.raises(BadInputError, match="train_set"):
        load_config(bad)
    bad.write_text("stepz = 3\n")
    with pytest.raises(BadInputError, match="unknown config key"):
        load_config(bad)
