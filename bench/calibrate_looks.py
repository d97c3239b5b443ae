"""Choose stage 1's look at each group of objects apart (``segment.LOOKS``).

    python bench/calibrate_looks.py [--data data/objectness] [--photos data/photos] [--jobs 2]

When the joint box of what stage 1 found is too large for the second look, each group of
instances that the objectness test keeps and that score at least ``LOOKS`` gets a look of
its own (:mod:`recognition.vision.looks`).
A look never enlarges the photo (its crop holds at least the network's input in photo
pixels), so on the 256-px scenes the other calibrations use it never runs: it is scored on
held-out scenes at the size of ordinary photos, 640 px (``autosweep synth 300 --seed 46000
--size 640 --style photographic`` and ``200 --seed 47000 --size 640``, generated into
``--data`` when missing; no shipped network was trained on these seeds, and
only an unshipped refinement trial at 256 px), with the shipped networks
and objectness model: mean mask IoU, AP and false parts per photo, as the benchmarks
score. The setting shipped is chosen by ``calibrate_fine.choose``'s rule: the best mean
IoU over both sets among those that leave the default-style set's AP@0.7 no lower, and
neither set with more false parts per photo, than without the looks; if none does, the
looks are left out. The real photos are never used.

Writes ``bench/results/looks.json`` (the grid) and prints the table the README quotes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_recognition import score_set
from calibrate_fine import arguments, choose, print_grid, search
from calibrate_objectness import HELD_OUT_640, _describe, _scenes

from recognition.vision.segment import LOOKS

#: Seed scores searched (None: no looks of their own).
SCORES = (None, 0.1, 0.2, 0.3)
#: The held-out sets at an ordinary photo's size (under ``--data`` in the
#: folder NAME_640; the keys are the roles ``calibrate_fine.choose`` reads).
SETS = HELD_OUT_640


def _score(looks: float | None, sets: dict[str, list[Path]]) -> dict[str, dict]:
    from recognition.vision.segment import Segmenter

    seg = Segmenter(threads=1, looks=looks)
    return {name: score_set(scenes, seg) for name, scenes in sets.items()}


def main() -> None:
    args = arguments(__doc__)
    sets = {name: _scenes(args.data, f"{name}_640", spec, args.photos) for name, spec in SETS.items()}
    grid: dict[float | None, dict[str, dict]] = {}
    search(list(SCORES), sets, args.jobs, grid, _score)
    best = choose(grid)
    out = {
        "sets": {name: _describe(spec) for name, spec in SETS.items()},
        "shipped_before": LOOKS,
        "chosen": best,
        "grid": [{"looks": v, **sets} for v, sets in grid.items()],
    }
    (ROOT / "bench" / "results" / "looks.json").write_text(json.dumps(out, indent=1) + "\n")
    print_grid("LOOKS", grid, best, lambda v: "no looks of their own" if v is None else f"{v}")


if __name__ == "__main__":
    main()
