"""Choose the fine pass for small objects (``FINE_MIN_SCORE``, ``FINE_BELOW``).

    python bench/calibrate_fine.py [--data data/objectness] [--photos data/photos] [--jobs 2]

Stage 1 also looks at the whole photo at ``FINE_SIDE`` (512 px), and its instances under
``FINE_BELOW`` of the frame that score at least ``FINE_MIN_SCORE`` replace the coarse
pass's of the same object (:mod:`recognition.vision.scales`). Each setting is scored, with
the shipped networks and objectness model, on the held-out synthetic sets of
``bench/calibrate_objectness.py`` (``autosweep synth 200 --seed 44000 --style
photographic`` and ``150 --seed 45000``, generated into ``--data`` when missing; no network
was trained on these seeds): mean mask IoU, AP and false parts per photo, as the
benchmarks score. First the score floor is searched at a share of 0.05, then the share at
the chosen floor. The setting to ship has the best mean IoU averaged over the two sets
among those that leave the default-style set's AP@0.7 no lower, and neither set with
more false parts per photo, than without the fine pass; if none does, the fine pass is
left out. The real photos are never used.

Writes ``bench/results/fine.json`` (the grid) and prints the table the README quotes.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_recognition import score_set
from calibrate_objectness import HELD_OUT_SETS, _describe, _scenes, held_out_cells

from recognition.vision.scales import FINE_BELOW, FINE_MIN_SCORE

#: Score floors searched first (at a share of 0.05), then shares (at the chosen floor).
SCORES = (0.3, 0.4, 0.5, 0.6, 0.7)
SHARES = (0.02, 0.05, 0.1)

Setting = tuple[float, float] | None  # (FINE_MIN_SCORE, FINE_BELOW), or no fine pass


def _score(setting: Setting, sets: dict[str, list[Path]]) -> dict[str, dict]:
    from recognition.vision.segment import Segmenter

    if setting is None:
        seg = Segmenter(threads=1, fine_side=None)
    else:
        seg = Segmenter(threads=1, fine_min_score=setting[0], fine_below=setting[1])
    return {name: score_set(scenes, seg) for name, scenes in sets.items()}


def choose(grid: dict[Setting, dict[str, dict]]) -> Setting:
    """The setting with the best mean IoU over both sets among those whose default-style
    AP@0.7 is no lower, and whose false parts per photo are no more on either set, than
    without the fine pass (None)."""
    base = grid[None]

    def fair(sets: dict[str, dict]) -> bool:
        return sets["held_out_default"]["ap70_mean"] >= base["held_out_default"]["ap70_mean"] and all(
            sets[n]["false_parts_per_photo"] <= base[n]["false_parts_per_photo"] for n in base
        )

    ok = [v for v, sets in grid.items() if v is not None and fair(sets)]
    return max(ok, key=lambda v: sum(s["iou_mean"] for s in grid[v].values()) / len(grid[v]), default=None)


def search(settings: list, sets: dict, jobs: int, grid: dict, score=None) -> None:
    """Score each of ``settings`` not yet in ``grid`` on ``sets`` with ``score(setting,
    sets)`` (default: the fine pass's), ``jobs`` at once, into ``grid``."""
    todo = [s for s in settings if s not in grid]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for setting, result in zip(todo, pool.map(score or _score, todo, [sets] * len(todo)), strict=True):
            grid[setting] = result
            print(setting, {n: (s["iou_mean"], s["ap70_mean"], s["false_parts_per_photo"]) for n, s in result.items()})


def print_grid(heading: str, grid: dict, best, label) -> None:
    """The grid as the Markdown table the README quotes: a row per setting, named by
    ``label(setting)`` in the first column (``heading``), the chosen one marked."""
    first = heading.count("|") + 1
    print(f"| {heading} | photographic IoU | AP@0.7 | false parts | default IoU | AP@0.7 | false parts |")
    print("|" + "---:|" * (first + 6))
    for v, s in grid.items():
        mark = " (chosen)" if v == best else ""
        print(f"| {label(v)}{mark} | {held_out_cells(s)}")


def arguments(doc: str) -> argparse.Namespace:
    """A calibration's command line (``--data``, ``--photos``, ``--jobs``), described by
    the first line of its ``doc``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "objectness")
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    ap.add_argument("--jobs", type=int, default=1, help="settings scored at once (one core each)")
    return ap.parse_args()


def main() -> None:
    args = arguments(__doc__)
    sets = {name: _scenes(args.data, name, spec, args.photos) for name, spec in HELD_OUT_SETS.items()}
    grid: dict[Setting, dict[str, dict]] = {}
    search([None, *((s, 0.05) for s in SCORES)], sets, args.jobs, grid)
    floor = (choose(grid) or (FINE_MIN_SCORE, FINE_BELOW))[0]
    search([(floor, share) for share in SHARES], sets, args.jobs, grid)
    best = choose(grid)
    out = {
        "sets": {name: _describe(spec) for name, spec in HELD_OUT_SETS.items()},
        "shipped_before": [FINE_MIN_SCORE, FINE_BELOW],
        "chosen": best,
        "grid": [{"fine_min_score": v and v[0], "fine_below": v and v[1], **sets} for v, sets in grid.items()],
    }
    (ROOT / "bench" / "results" / "fine.json").write_text(json.dumps(out, indent=1) + "\n")
    print_grid(
        "FINE_MIN_SCORE | FINE_BELOW", grid, best, lambda v: "no fine pass | " if v is None else f"{v[0]} | {v[1]}"
    )


if __name__ == "__main__":
    main()
