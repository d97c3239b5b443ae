"""Benchmark: the focal length from the boxes' whole outlines against their end faces'
vanishing points.

    python bench/bench_focal_box.py [--quick]

For each seeded synthetic set below (256 px, clutter included, generated in a temporary
folder), every scene's true masks go through the modeling stage's focal estimate
(`recognition.modeling.focal.estimate_focal`, at the stage's working resolution, with
the trajectory classifier's curved probabilities) with no camera given, with the boxes'
outlines (`box_focal`) and without them (the previous release: the end faces' vanishing
points first). The set marked "development" is the one the weight was chosen on; the
others were scored once it was set. Writes bench/results/focal_box.json and prints the
Markdown table quoted in the README. ``--quick`` takes the first ten scenes of each set.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from bench_focal_rim import error_stats, scene_masks, scored_sets

RESULTS = Path(__file__).resolve().parent / "results"
BOXES = ("box", "book", "fridge", "tapered_block")

#: (count, seed, families, role)
SETS = (
    (40, 7030, BOXES, "development"),
    (40, 7031, BOXES, "held out"),
    (40, 7032, BOXES, "held out"),
    (90, 101, (), "the modeling benchmark's set"),
)


def score(scene: Path, classifier) -> dict | None:
    """One scene's focal errors with and without the boxes' outlines, and the seconds."""
    from recognition.modeling.focal import estimate_focal

    loaded = scene_masks(scene, classifier)
    if loaded is None:
        return None
    masks, labels, curved, truth = loaded
    row: dict = {"scene": scene.name}
    for key, boxes in (("boxes", True), ("before", False)):
        t = time.perf_counter()
        f = estimate_focal(masks, labels, masks.width / 2, masks.height / 2, curved, boxes=boxes)
        row[f"{key}_seconds"] = time.perf_counter() - t
        row[f"{key}_error"] = abs(f / truth - 1)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="ten scenes a set")
    args = ap.parse_args()
    out = []
    for name, role, rows in scored_sets(SETS, score, args.quick):
        entry: dict = {"set": name, "role": role, "scenes": len(rows)}
        for key in ("boxes", "before"):
            entry[key] = {
                **error_stats([r[f"{key}_error"] for r in rows]),
                "seconds_mean": statistics.mean(r[f"{key}_seconds"] for r in rows),
            }
        entry["rows"] = rows
        out.append(entry)
    if not args.quick:
        (RESULTS / "focal_box.json").write_text(json.dumps(out, indent=1) + "\n")
    print("| set | role | scenes | focal error median | mean | over 25% | seconds a scene |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for s in out:
        b, p = s["boxes"], s["before"]
        print(
            f"| `{s['set']}` | {s['role']} | {s['scenes']} | "
            f"{100 * p['focal_err_median']:.1f}% → {100 * b['focal_err_median']:.1f}% | "
            f"{100 * p['focal_err_mean']:.1f}% → {100 * b['focal_err_mean']:.1f}% | "
            f"{100 * p['share_over_25pct']:.0f}% → {100 * b['share_over_25pct']:.0f}% | "
            f"{p['seconds_mean']:.3f} → {b['seconds_mean']:.3f} |"
        )


if __name__ == "__main__":
    main()
