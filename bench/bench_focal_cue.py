"""Benchmark: does the silhouette tell the field of view? (the focal estimate's evidence)

    python bench/bench_focal_cue.py [--count 90] [--seed 101]

For every scene of the fixed synthetic set without a rectangle profile (those get the
focal length from the rectangle's vanishing points), the model is fitted to the true
masks at 13 fields of view from 20 to 80 degrees (masks at 128 px) and scored by
silhouette IoU. It prints how much the IoU varies over the range, and the median focal
error of two estimates: the FoV with the best silhouette (what `estimate_focal` did
before), and the fallback it uses now, COLMAP's default focal of 1.2 x the image's long
side. Writes bench/results/focal_cue.json.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
from pathlib import Path

import numpy as np

from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.pipeline.run import trajectory_classifier
from recognition.masks import read_masks
from recognition.modeling import DEFAULT_FOCAL_PER_SIDE, downsample, fit_all, silhouette_iou
from recognition.modeling.labelling import label_instances
from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results"
GRID_DEG = np.linspace(20.0, 80.0, 13)


def _profile(scene: Path, classifier) -> list[float] | None:
    masks, _ = downsample(read_masks(scene / "masks"), 128)
    if any(not p.cls.is_cylinder for p in masks.profiles):
        return None
    labels = label_instances(masks)
    profiles = masks.union(masks.profiles)
    curved = {b.name: classifier.p_curved(b.mask, profiles) for b in masks.bodies}
    target = masks.union()
    scores = []
    for fov in GRID_DEG:
        k = Intrinsics.square(0.5 * masks.height / math.tan(math.radians(fov) / 2), masks.width, masks.height)
        try:
            fitted, _ = fit_all(masks, labels, k, [], curved)
        except Exception:
            fitted = []
        scores.append(silhouette_iou(fitted, k, target) if fitted else -1.0)
    return scores


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=90)
    ap.add_argument("--seed", type=int, default=101)
    args = ap.parse_args()
    classifier = trajectory_classifier()
    focal = lambda fov: 0.5 / math.tan(math.radians(fov) / 2)  # noqa: E731 - per image side
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        generate(SynthConfig(count=args.count, seed=args.seed, size=256), Path(tmp), progress=False)
        for scene in sorted(Path(tmp).glob("scene_*")):
            scores = _profile(scene, classifier)
            if scores is None or max(scores) < 0:
                continue
            meta = json.loads((scene / "scene.json").read_text())
            true_f = focal(meta["view"]["vfov_deg"])
            best = float(GRID_DEG[int(np.argmax(scores))])
            ok = [s for s in scores if s >= 0]
            rows.append(
                {
                    "scene": scene.name,
                    "group": meta["group"],
                    "true_fov": meta["view"]["vfov_deg"],
                    "iou_range": max(ok) - min(ok),
                    "iou_at_best": max(ok),
                    "err_best_silhouette": abs(focal(best) / true_f - 1),
                    "err_default": abs(DEFAULT_FOCAL_PER_SIDE / true_f - 1),
                }
            )
    med = lambda k: statistics.median(r[k] for r in rows)  # noqa: E731
    out = {
        "set": f"autosweep synth {args.count} --seed {args.seed} --size 256",
        "scenes": len(rows),
        "iou_range_median": med("iou_range"),
        "focal_err_median_best_silhouette": med("err_best_silhouette"),
        "focal_err_median_default": med("err_default"),
        "rows": rows,
    }
    (RESULTS / "focal_cue.json").write_text(json.dumps(out, indent=1) + "\n")
    print(f"{len(rows)} scenes without a rectangle profile")
    print(f"silhouette IoU range over FoV 20-80 deg: median {out['iou_range_median']:.3f}")
    print(
        f"median focal error: best silhouette {100 * out['focal_err_median_best_silhouette']:.1f}%, default 1.2 x long side {100 * out['focal_err_median_default']:.1f}%"
    )


if __name__ == "__main__":
    main()
