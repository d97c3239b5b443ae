"""The layout breakdown of ``bench/bench_layouts.py``: one photo's foreground IoU, recall
and precision, and their means per group."""

from __future__ import annotations

from pathlib import Path

import pytest

from recognition.synth.engine import SynthConfig, write_scene
from recognition.vision.segment import Segmenter
from tests.helpers import bench_module

BENCH = bench_module("bench_layouts")


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layouts")
    write_scene(SynthConfig(count=1, seed=11, size=256, families=("can",), clutter=False), 0, out)
    return out / "scene_000000"


def test_a_found_can_scores_on_its_foreground(scene: Path) -> None:
    row = BENCH.scene_row(scene, Segmenter(threads=1))
    assert row["layout"] == "default" and row["family"] == "can" and not row["empty"]
    assert row["iou"] > 0.7 and row["recall"] > 0.7 and row["precision"] > 0.7


def test_nothing_found_is_no_recall_and_no_precision(scene: Path) -> None:
    # No instance scores above 1: the segmenter finds nothing, which is scored, not raised.
    row = BENCH.scene_row(scene, Segmenter(threads=1, min_score=1.01))
    assert row["iou"] == 0.0 and row["recall"] == 0.0 and row["precision"] is None


def test_groups_average_where_defined() -> None:
    rows = [
        {"layout": "a", "iou": 1.0, "recall": None, "precision": None},
        {"layout": "a", "iou": 0.5, "recall": 0.4, "precision": 0.8},
        {"layout": "b", "iou": 0.2, "recall": 0.2, "precision": 1.0},
    ]
    groups = BENCH.grouped(rows, "layout")
    assert groups["a"] == {"photos": 2, "iou": 0.75, "recall": 0.4, "precision": 0.8}
    assert groups["b"]["photos"] == 1
