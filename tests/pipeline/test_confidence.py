"""Confidence: per part and per model in parts.json and the summary, a warning when the
model is probably wrong, and --min-confidence dropping what falls below it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode
from autosweep_cad.graph import load_graph
from tests.helpers import ROOT

SAMPLE = ROOT / "samples" / "mug.jpg"
SAMPLE_MASKS = ROOT / "samples" / "mug_masks"


def _run(argv: list, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sample_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("conf") / "mug"
    assert main(["run", str(SAMPLE), "--masks", str(SAMPLE_MASKS), "-o", str(out), "-q"]) == 0
    return out


def test_parts_json_carries_calibrated_confidences(sample_run):
    doc = json.loads((sample_run / "parts.json").read_text())
    assert 0.0 <= doc["confidence"] <= 1.0
    assert all(0.0 <= p["confidence"] <= 1.0 for p in doc["parts"])
    # The sample's own masks explain its model well: both parts and the model are trusted.
    assert doc["confidence"] >= 0.5 and min(p["confidence"] for p in doc["parts"]) >= 0.5
    # And the file is still a part graph that loads, confidences included.
    g = load_graph(sample_run / "parts.json")
    assert g.confidence == doc["confidence"] and g.part("handle_0").confidence is not None


def test_the_summary_line_says_the_confidence(tmp_path, capsys):
    code, out, _ = _run(["run", SAMPLE, "--masks", SAMPLE_MASKS, "-o", tmp_path / "o"], capsys)
    assert code == 0 and "confidence 0." in out.splitlines()[-1]


def _ring_masks(folder: Path) -> Path:
    # A body mask that no swept part explains: a thin ring around an empty middle, capped
    # by a profile. The model is built, and it is probably wrong: the run must say so.
    folder.mkdir()
    yy, xx = np.mgrid[0:256, 0:256]
    r = np.hypot(xx - 128, yy - 150)
    body = (r > 80) & (r < 92)
    prof = ((xx - 128) / 40.0) ** 2 + ((yy - 40) / 12.0) ** 2 <= 1
    Image.fromarray(body.astype(np.uint8) * 255).save(folder / "cylinder_body_0.png")
    Image.fromarray(prof.astype(np.uint8) * 255).save(folder / "cylinder_profile_0.png")
    return folder


def test_a_probably_wrong_model_is_flagged_on_stderr(tmp_path, capsys):
    photo = tmp_path / "p.png"
    Image.fromarray(np.full((256, 256, 3), 200, np.uint8)).save(photo)
    masks = _ring_masks(tmp_path / "m")
    code, _, err = _run(["run", photo, "--masks", masks, "-o", tmp_path / "o", "--fov", "45"], capsys)
    assert code == 0
    low = [line for line in err.splitlines() if line.startswith("warning: low confidence (")]
    assert len(low) == 1 and "see overlay.png" in low[0]
    assert json.loads((tmp_path / "o" / "parts.json").read_text())["confidence"] < 0.5


def test_min_confidence_drops_parts_and_ends_with_nothing_found(tmp_path, capsys, sample_run):
    confs = [p["confidence"] for p in json.loads((sample_run / "parts.json").read_text())["parts"]]
    # Between the two parts' confidences: the weaker one (and what hangs from it) goes.
    cut = 0.5 * (min(confs) + max(confs))
    code, _, err = _run(
        ["run", SAMPLE, "--masks", SAMPLE_MASKS, "-o", tmp_path / "some", "--min-confidence", cut], capsys
    )
    assert code == 0 and "below --min-confidence" in err
    kept = json.loads((tmp_path / "some" / "parts.json").read_text())["parts"]
    assert 0 < len(kept) < len(confs) and all(p["confidence"] >= cut for p in kept)
    # No confidence is certainty: at 1, nothing is left, and nothing is written.
    code, _, err = _run(
        ["run", SAMPLE, "--masks", SAMPLE_MASKS, "-o", tmp_path / "none", "--min-confidence", 1], capsys
    )
    assert code == ExitCode.NOTHING_FOUND and "no part" in err
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize("value", ["-0.1", "1.5", "nan"])
def test_min_confidence_outside_0_1_is_bad_input(tmp_path, capsys, value):
    code, _, err = _run(
        ["run", SAMPLE, "--masks", SAMPLE_MASKS, "-o", tmp_path / "o", "--min-confidence", value], capsys
    )
    assert code == ExitCode.BAD_INPUT and "--min-confidence" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
