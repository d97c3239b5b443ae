"""Benchmark: the focal length estimated from the masks (far rims, coaxial profiles, rectangles, the default).

    python bench/bench_focal_rim.py [--quick]

For each seeded synthetic set below (256 px, clutter included, generated in a temporary
folder), every scene's true masks go through the modeling stage's focal estimate
(`recognition.modeling.focal.estimate_focal`, at the stage's working resolution, with the
trajectory classifier's curved probabilities) with no camera given, and its error is
set against the truth and against the typical camera's default (1.2 x the long side).
The sets marked "development" are those the far rim's constants (and the coaxial
pair's, on the lamps) were chosen on; the others were scored once the constants were set. Writes bench/results/focal_rim.json
and prints the Markdown table quoted in docs/modeling.md. ``--quick`` takes the first
ten scenes of each set (a smoke run).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results"

#: (count, seed, families, role): the sets the far rim was developed on, then held out.
SETS = (
    (90, 7006, (), "development"),
    (40, 7002, ("mug",), "development"),
    (40, 7010, ("bottle", "vase", "can"), "development"),
    (40, 7012, ("cup",), "development"),
    (40, 7001, ("teapot",), "development"),
    (40, 7011, ("bottle", "vase", "can"), "held out"),
    (40, 7004, ("teapot",), "held out"),
    (30, 7003, ("tap",), "held out"),
    (40, 7050, ("lamp",), "development"),
    (40, 7051, ("lamp",), "held out"),
    (90, 101, (), "the modeling benchmark's set"),
)


def scene_masks(scene: Path, classifier):
    """A generated scene's true masks at the stage's working resolution, their labels,
    the classifier's curved probabilities and the true focal length (pixels there); None
    where the stage would refuse the masks."""
    from recognition.masks import MaskError, read_masks
    from recognition.modeling.labelling import label_instances
    from recognition.modeling.stage import WORK_PX, downsample

    try:
        masks, _ = downsample(read_masks(scene / "masks"), WORK_PX)
    except MaskError:  # a generated instance in two regions: the modeling stage refuses it too
        return None
    meta = json.loads((scene / "scene.json").read_text())
    truth = 0.5 * masks.height / math.tan(math.radians(meta["view"]["vfov_deg"]) / 2)
    profiles = masks.union(masks.profiles)
    curved = {b.name: classifier.p_curved(b.mask, profiles) for b in masks.bodies}
    return masks, label_instances(masks), curved, truth


def score(scene: Path, classifier) -> dict | None:
    """One scene's estimated and default focal errors, and which cue gave the estimate
    (``coaxial`` where a coaxial pair was read, its terms summed with any far rim's)."""
    from recognition.modeling.focal import DEFAULT_FOCAL_PER_SIDE, coaxial_focal, estimate_focal, rim_focal

    loaded = scene_masks(scene, classifier)
    if loaded is None:
        return None
    masks, labels, curved, truth = loaded
    t = time.perf_counter()
    # The rims against what came before them; the boxes' outlines are bench_focal_box's.
    f = estimate_focal(masks, labels, masks.width / 2, masks.height / 2, curved, boxes=False)
    seconds = time.perf_counter() - t
    rim = rim_focal(masks, labels, curved)
    default = DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height)
    if coaxial_focal(masks, labels, curved) is not None:
        cue = "coaxial"
    else:
        cue = "rim" if rim is not None and f == rim else ("default" if f == default else "rectangle")
    return {
        "scene": scene.name,
        "error": abs(f / truth - 1),
        "default_error": abs(default / truth - 1),
        "cue": cue,
        "seconds": seconds,
    }


def scored_sets(sets, score, quick: bool):
    """Each set of ``sets`` (count, seed, families, role) generated in a temporary folder
    and every scene scored by ``score(scene, classifier)`` (None: left out): yields the
    set's command line, its role and the rows. ``quick``: ten scenes a set."""
    from autosweep_cad.pipeline.run import trajectory_classifier

    classifier = trajectory_classifier()
    for count, seed, families, role in sets:
        count = min(count, 10) if quick else count
        with tempfile.TemporaryDirectory() as tmp:
            generate(SynthConfig(count=count, seed=seed, size=256, families=families), Path(tmp), progress=False)
            rows = [r for r in (score(s, classifier) for s in sorted(Path(tmp).glob("scene_*"))) if r is not None]
        yield f"synth {count} --seed {seed}" + (f" --families {','.join(families)}" if families else ""), role, rows


def error_stats(err: list[float]) -> dict:
    """The median, mean and share over 25% of a set's focal errors, as the focal benches report them."""
    return {
        "focal_err_median": statistics.median(err),
        "focal_err_mean": statistics.mean(err),
        "share_over_25pct": sum(e > 0.25 for e in err) / len(err),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="ten scenes a set")
    args = ap.parse_args()
    out = []
    for name, role, rows in scored_sets(SETS, score, args.quick):
        err = [r["error"] for r in rows]
        out.append(
            {
                "set": name,
                "role": role,
                "scenes": len(rows),
                "rim_used": sum(r["cue"] == "rim" for r in rows),
                "coaxial_used": sum(r["cue"] == "coaxial" for r in rows),
                **error_stats(err),
                "default_err_median": statistics.median(r["default_error"] for r in rows),
                "seconds_mean": statistics.mean(r["seconds"] for r in rows),
                "rows": rows,
            }
        )
    if not args.quick:
        (RESULTS / "focal_rim.json").write_text(json.dumps(out, indent=1) + "\n")
    print("| set | role | scenes | far rim used | coaxial pair used | focal error median (default) | mean | over 25% |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for s in out:
        print(
            f"| `{s['set']}` | {s['role']} | {s['scenes']} | {s['rim_used']} | {s['coaxial_used']} | "
            f"{100 * s['focal_err_median']:.1f}% ({100 * s['default_err_median']:.1f}%) | "
            f"{100 * s['focal_err_mean']:.1f}% | {100 * s['share_over_25pct']:.0f}% |"
        )


if __name__ == "__main__":
    main()
