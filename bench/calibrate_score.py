"""Choose the segmenter's confidence threshold on the validation scenes.

    python bench/calibrate_score.py [--set data/val] [--count 150] [--geonet PATH]

Scores the shipped GeoNet (+ refinement) on the first COUNT scenes of an `autosweep synth`
validation set (seed 2000: neither the training set nor the benchmark's test set) for a
range of thresholds, and prints mean mask IoU, AP@0.7 and false parts per photo for each.
The threshold with the best mean IoU becomes ``recognition.vision.segment.MIN_SCORE``
(photographic validation scenes, seed 8500, since the seventh GeoNet run: that is the
domain the shipped network is for, and the one with parts on the background to refuse).
Real photos are never used.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_recognition import score_set

from recognition.vision.segment import Segmenter


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=Path, default=ROOT / "data" / "val")
    ap.add_argument("--count", type=int, default=150)
    ap.add_argument("--geonet", type=Path, default=None, help="GeoNet checkpoint (default: the shipped one)")
    args = ap.parse_args()
    scenes = sorted(p for p in args.set.glob("scene_*") if (p / "scene.json").is_file())[: args.count]
    print("| threshold | mean IoU | AP@0.5 | AP@0.7 | false parts per photo |")
    print("|---:|---:|---:|---:|---:|")
    for t in (0.05, 0.1, 0.2, 0.3, 0.4):
        s = score_set(scenes, Segmenter(geonet=args.geonet, min_score=t))
        print(
            f"| {t} | {s['iou_mean']:.3f} | {s['ap50_mean']:.3f} | {s['ap70_mean']:.3f} | "
            f"{s['false_parts_per_photo']:.2f} |"
        )


if __name__ == "__main__":
    main()
