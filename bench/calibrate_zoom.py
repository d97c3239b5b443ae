"""Choose when GeoNet takes its second, enlarged look at the object (``ZOOM_BELOW``).

    python bench/calibrate_zoom.py [--data data/objectness] [--photos data/photos]

Stage 1 sees the photo at 256 px. Where the object's box, grown by ``ZOOM_MARGIN`` on
each side, is below ``ZOOM_BELOW`` of the photo's longer side, the box is cropped,
enlarged to the network's input and segmented again
(:meth:`~recognition.vision.segment.Segmenter.proposals`). Every value of a grid is
scored, with the shipped networks and objectness model, on the held-out synthetic sets
of ``bench/calibrate_objectness.py`` (``autosweep synth 200 --seed 44000 --style
photographic`` and ``150 --seed 45000``, generated into ``--data`` when missing; no
network was trained on these seeds): mean mask IoU, AP and false parts per photo, as the
benchmarks score. The value with the best mean IoU averaged over the two sets, among
those that leave the default-style set's AP@0.7 no lower than the shipped value's, is
the one to ship. The real photos are never used.

Writes ``bench/results/zoom.json`` (the grid) and prints the table the README quotes.
The share was chosen with 0.7 shipped and the objectness model fitted on its proposals
(docs/recognition.md keeps that grid); the committed grid is the re-run after the fine
pass (``bench/calibrate_fine.py``) and the objectness model's refit on its proposals,
which chose 0.85 again.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_recognition import score_set
from calibrate_objectness import HELD_OUT_SETS, _describe, _scenes, held_out_cells

from recognition.vision.segment import ZOOM_BELOW, Segmenter

#: 1.0: a second look whenever the object's grown box is smaller than the photo.
GRID = (0.6, 0.7, 0.8, 0.85, 0.9, 1.0)


def choose(grid: dict[float, dict[str, dict]], shipped: float) -> float:
    """The value with the best mean IoU over both sets among those whose default-style
    AP@0.7 is no lower than ``shipped``'s."""
    floor = grid[shipped]["held_out_default"]["ap70_mean"]
    fair = [v for v, sets in grid.items() if sets["held_out_default"]["ap70_mean"] >= floor]
    return max(fair, key=lambda v: sum(s["iou_mean"] for s in grid[v].values()) / len(grid[v]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "objectness")
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    args = ap.parse_args()
    sets = {name: _scenes(args.data, name, spec, args.photos) for name, spec in HELD_OUT_SETS.items()}
    grid: dict[float, dict[str, dict]] = {}
    for value in sorted({*GRID, ZOOM_BELOW}):
        seg = Segmenter(zoom_below=value)
        grid[value] = {name: score_set(scenes, seg) for name, scenes in sets.items()}
        print(value, {n: (s["iou_mean"], s["ap70_mean"], s["false_parts_per_photo"]) for n, s in grid[value].items()})
    best = choose(grid, ZOOM_BELOW)
    out = {
        "sets": {name: _describe(spec) for name, spec in HELD_OUT_SETS.items()},
        "shipped_before": ZOOM_BELOW,
        "chosen": best,
        "grid": {str(v): sets for v, sets in grid.items()},
    }
    (ROOT / "bench" / "results" / "zoom.json").write_text(json.dumps(out, indent=1) + "\n")
    print("| ZOOM_BELOW | photographic IoU | AP@0.7 | false parts | default IoU | AP@0.7 | false parts |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for v, s in grid.items():
        mark = " (chosen)" if v == best else ""
        print(f"| {v}{mark} | {held_out_cells(s)}")


if __name__ == "__main__":
    main()
