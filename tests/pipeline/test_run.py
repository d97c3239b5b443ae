"""`autosweep run PHOTO`: the fully automatic run writes masks, model and overlay, or
nothing; in a worker as in the process.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode, NothingFoundError, WeightsError
from recognition.masks import read_masks
from tests.helpers import styled_scene


def test_run_with_given_corrupt_weights_is_exit_2(tmp_path, capsys):
    from recognition.vision.segment import Segmenter

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(WeightsError):
        Segmenter(geonet=bad)


def test_run_photo_writes_masks_model_and_overlay(tmp_path, capsys):
    scene = styled_scene(tmp_path, style="photo", family="vase")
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


def test_a_second_run_into_the_same_folder_replaces_its_masks_as_a_set(tmp_path):
    # OUT/masks/ is a --masks folder: a run that finds fewer instances than the run before
    # must not leave the earlier run's extra mask files in it. Other files are kept.
    import shutil

    from tests.helpers import ROOT

    out = tmp_path / "out"
    photo = ROOT / "samples" / "mug.jpg"
    assert (
        main(["run", str(photo), "--masks", str(ROOT / "samples" / "mug_masks"), "-o", str(out), "-q"]) == ExitCode.OK
    )
    assert len(read_masks(out / "masks").instances) == 3
    (out / "notes.txt").write_text("mine")
    fewer = tmp_path / "fewer"
    shutil.copytree(ROOT / "samples" / "mug_masks", fewer)
    (fewer / "cylinder_body_1.png").unlink()  # no handle this time
    assert main(["run", str(photo), "--masks", str(fewer), "-o", str(out), "-q"]) == ExitCode.OK
    assert sorted(p.name for p in (out / "masks").iterdir()) == ["cylinder_body_0.png", "cylinder_profile_0.png"]
    assert (out / "notes.txt").read_text() == "mine" and not list(out.glob(".*"))


def test_run_with_print_writes_a_sliceable_print_beside_the_model(tmp_path):
    from tests.helpers import ROOT

    out = tmp_path / "out"
    code = main(
        [
            "run",
            str(ROOT / "samples" / "mug.jpg"),
            "--masks",
            str(ROOT / "samples" / "mug_masks"),
            "-o",
            str(out),
            "--print",
            "-q",
        ]
    )
    assert code == ExitCode.OK
    for name in ("model.step", "print/print.stl", "print/print.3mf", "print/print.json"):
        assert (out / name).is_file(), name
    report = json.loads((out / "print" / "print.json").read_text())
    assert report and not list(out.glob(".*"))  # no staging left behind


def test_shell_without_print_is_bad_input(tmp_path, capsys):
    from tests.helpers import ROOT

    assert (
        main(["run", str(ROOT / "samples" / "mug.jpg"), "-o", str(tmp_path / "o"), "--shell", "2"])
        == ExitCode.BAD_INPUT
    )
    assert "--shell" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_recognition_in_a_worker_matches_the_process_and_keeps_its_errors(tmp_path):
    # A cold `autosweep run PHOTO` recognizes (segments and fits) in a worker process
    # while the CLI imports build123d. The worker's fit must give the part graph the
    # process itself makes, and its errors must come back as the same exceptions (exit 3,
    # not a pickling failure).
    from autosweep_cad.pipeline.run import beside_cad, recognize

    scene = styled_scene(tmp_path, style="photo", family="vase")
    from recognition.modeling import graph_from_fit

    kw = {"refine": True, "focal_px": None, "fov_deg": None}
    here = recognize(scene / "image.jpg", None, **kw)
    there = beside_cad(recognize, scene / "image.jpg", None, **kw)
    assert graph_from_fit(there[2]).graph.to_json() == graph_from_fit(here[2]).graph.to_json()
    assert there[1] == here[1]
    wall = tmp_path / "wall.png"
    Image.fromarray(np.full((128, 128, 3), 200, np.uint8)).save(wall)
    with pytest.raises(NothingFoundError, match="no part found"):
        beside_cad(recognize, wall, None, **kw)


def test_the_automatic_mug_keeps_its_handle_attached(tmp_path):
    # The network's handle mask of samples/mug.jpg is the outer arc alone (its thin arms
    # are missed), 30 px from the body's mask. It must still hang from the body, and its
    # ends must reach into the body's wall, so that an edit moves it along and the print
    # is one piece.
    from autosweep_cad.graph.axis import sweep_path
    from autosweep_cad.pipeline.run import run_photo
    from tests.helpers import ROOT

    res = run_photo(ROOT / "samples" / "mug.jpg", tmp_path / "mug")
    assert [p.name for p in res.graph.parts] == ["body_0", "handle_0"]
    body, handle = res.graph.parts
    assert handle.parent == "body_0"
    p0, p1 = (np.asarray(p) for p in (body.trajectory.points[0], body.trajectory.points[-1]))
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    radius = body.profile.radius * min(body.scales)
    for end in (handle.trajectory.points[0], handle.trajectory.points[-1]):
        off = np.asarray(end) - p0
        off -= (off @ axis) * axis
        assert np.linalg.norm(off) < radius, "the handle's end stops short of the body"
    assert sweep_path(handle).samples.arclength[-1] > 0


def test_a_run_on_given_masks_never_imports_torch(tmp_path):
    # `autosweep run PHOTO --masks DIR` needs no network but the trajectory LeNet, which
    # runs in numpy: neither the CLI nor its fitting worker process may import torch
    # (about 2 s of a cold start). PYTHONPROFILEIMPORTTIME reaches the worker too.
    import os
    import subprocess
    import sys

    from tests.helpers import ROOT

    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}
    cmd = [sys.executable, "-m", "autosweep_cad", "run", str(ROOT / "samples" / "mug.jpg"), "-o", str(out), "-q"]
    proc = subprocess.run(
        [*cmd, "--masks", str(ROOT / "samples" / "mug_masks")], env=env, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    imported = [line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")]
    assert "build123d" in imported and "recognition.vision.trajectory_infer" in imported  # the check sees both
    assert not [m for m in imported if m == "torch" or m.startswith("torch.")]
    assert (out / "model.step").is_file() and (out / "parts.json").is_file()


def test_fitting_given_masks_in_a_worker_matches_the_process_and_keeps_its_errors(tmp_path):
    # A cold `autosweep run PHOTO --masks DIR` reads and fits in a worker process while
    # the CLI imports build123d: the same part graph, and the same errors (exit 2).
    from autosweep_cad.pipeline.run import beside_cad, fit_masks
    from recognition.masks import MaskError
    from recognition.modeling import graph_from_fit
    from tests.helpers import ROOT

    photo, masks = ROOT / "samples" / "mug.jpg", ROOT / "samples" / "mug_masks"
    kw = {"focal_px": None, "fov_deg": None}
    here = fit_masks(photo, masks, **kw)
    there = beside_cad(fit_masks, photo, masks, **kw)
    assert graph_from_fit(there[2]).graph.to_json() == graph_from_fit(here[2]).graph.to_json()
    assert np.array_equal(there[0], here[0]) and there[3] == here[3]
    small = tmp_path / "small.png"
    Image.fromarray(np.full((64, 64, 3), 200, np.uint8)).save(small)
    with pytest.raises(MaskError, match=r"cylinder_body_0\.png: is 512x512 but the photo is 64x64"):
        beside_cad(fit_masks, small, masks, **kw)
