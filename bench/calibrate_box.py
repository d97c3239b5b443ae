"""Choose the score a box prompt's object must reach, on the validation scenes.

    python bench/calibrate_box.py [--set data/val] [--count 150] [--seed 0]

A crop of background texture, enlarged to the network's input, can look like parts to
GeoNet (a checkered floor's squares as cuboids), so ``autosweep run --box`` asks the most
confident body inside the box for more than the whole photo's ``MIN_SCORE``. On the first
COUNT scenes of an `autosweep synth` validation set (seed 2000: neither the training set nor
the benchmark's test set) this draws two kinds of boxes: around the true object (its masks'
bounding box grown by 0-10% of its size on each side, as a user draws one) and on background
(a corner square of a quarter of the photo that no true mask comes within 8 px of). For each
it takes the best body score that ``Segmenter.in_box`` keeps (stage 1 only: refinement moves
boundaries, not scores) and prints, per threshold, the share of object boxes kept and of
background boxes refused. The threshold with the best balanced accuracy becomes
``recognition.vision.segment.BOX_MIN_SCORE``. Real photos are never used.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from autosweep_cad.errors import NothingFoundError
from recognition.masks import Box, load_photo
from recognition.synth.engine import scene_masks
from recognition.vision.segment import Segmenter


def _object_box(union: np.ndarray, rng: np.random.Generator) -> Box:
    ys, xs = np.nonzero(union)
    h, w = union.shape
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    gx, gy = rng.uniform(0, 0.1, 2) * (x1 - x0), rng.uniform(0, 0.1, 2) * (y1 - y0)
    return Box(
        max(0, int(x0 - gx[0])), max(0, int(y0 - gy[0])), min(w, int(x1 + gx[1]) + 1), min(h, int(y1 + gy[1]) + 1)
    )


def _background_boxes(union: np.ndarray) -> list[Box]:
    h, w = union.shape
    s = max(h, w) // 4
    out = []
    for x0 in (0, w - s):
        for y0 in (0, h - s):
            near = union[max(0, y0 - 8) : y0 + s + 8, max(0, x0 - 8) : x0 + s + 8]
            if not near.any():
                out.append(Box(x0, y0, x0 + s, y0 + s))
    return out


def _best_body_score(seg: Segmenter, photo: np.ndarray, box: Box) -> float:
    try:
        s = seg.in_box(photo, box)
    except NothingFoundError:
        return 0.0
    return max(s.scores[i.name] for i in s.masks.bodies)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=Path, default=ROOT / "data" / "val")
    ap.add_argument("--count", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0, help="seed of the boxes' jitter")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    seg = Segmenter(refine=False, box_min_score=0.0)
    scenes = sorted(p for p in args.set.glob("scene_*") if (p / "scene.json").is_file())[: args.count]
    objects, backgrounds = [], []
    for d in scenes:
        photo = load_photo(d / "image.jpg")
        union = np.any([m for _, m in scene_masks(d)], axis=0)
        objects.append(_best_body_score(seg, photo, _object_box(union, rng)))
        backgrounds += [_best_body_score(seg, photo, b) for b in _background_boxes(union)]
    obj, bg = np.array(objects), np.array(backgrounds)
    print(f"{len(obj)} object boxes, {len(bg)} background boxes from {len(scenes)} scenes of {args.set}")
    print("| threshold | object boxes kept | background boxes refused | balanced accuracy |")
    print("|---:|---:|---:|---:|")
    for t in (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5):
        kept, refused = (obj >= t).mean(), (bg < t).mean()
        print(f"| {t} | {kept:.3f} | {refused:.3f} | {(kept + refused) / 2:.3f} |")


if __name__ == "__main__":
    main()
