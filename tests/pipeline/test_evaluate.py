"""The evaluation kit on a tiny synthetic set and a tiny 'real' folder."""

from __future__ import annotations

import json
import shutil

import pytest

from autosweep_cad.cli import main
from autosweep_cad.pipeline.evaluate import EvalConfig, evaluate
from recognition.synth.engine import SynthConfig, generate


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    d = tmp_path_factory.mktemp("set")
    generate(
        SynthConfig(count=3, seed=3, size=128, families=("can", "box", "cup"), clutter=False, workers=1),
        d,
        progress=False,
    )
    return d


def test_report_on_a_synthetic_set(tiny_set, tmp_path):
    report = evaluate(tiny_set, tmp_path / "r", EvalConfig(known_camera=True), progress=False)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["errors.png", "report.json", "report.md", "worst.png"]
    s = report["summary"]["all"]
    assert s["scenes"] == 3 and s["modeled"] == 3
    assert s["valid_rate"] == 1.0
    assert 0.7 <= s["iou_mean"] <= 1.0  # a regression floor at 128 px, not the target
    assert 0 < s["err3d_median"] < 0.1
    assert s["focal_err_median"] == 0.0  # the camera was given
    assert json.loads((tmp_path / "r" / "report.json").read_text())["summary"]["all"]["scenes"] == 3


def test_real_folders_get_silhouette_metrics(tiny_set, tmp_path):
    real = tmp_path / "real"
    for i, scene in enumerate(sorted(tiny_set.glob("scene_*"))[:2]):
        (real / f"photo{i}").mkdir(parents=True)
        shutil.copy(scene / "image.jpg", real / f"photo{i}" / "image.jpg")
        shutil.copytree(scene / "masks", real / f"photo{i}" / "masks")
    report = evaluate(real, tmp_path / "r", progress=False)
    rows = report["rows"]
    assert [r["scene"] for r in rows] == ["photo0", "photo1"]
    assert all("iou" in r and "err3d" not in r for r in rows)


def test_eval_with_predicted_masks_reports_the_mask_metrics(tiny_set, tmp_path):
    out = tmp_path / "r"
    assert main(["eval", str(tiny_set), "-o", str(out), "--masks", "predicted", "-q"]) == 0
    report = json.loads((out / "report.json").read_text())
    masks = report["summary"]["masks"]
    for key in ("iou_mean", "ap50_mean", "ap70_mean", "ap90_mean"):
        assert 0.0 <= masks[key] <= 1.0, key
    assert "AP@0.7" in (out / "report.md").read_text()


def test_eval_cli_errors(tiny_set, tmp_path, capsys):
    assert main(["eval", str(tmp_path / "nowhere"), "-o", str(tmp_path / "r")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
