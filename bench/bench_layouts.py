"""Benchmark: where the segmenter loses the object on photographic scenes (issue 15).

    python bench/bench_layouts.py [--data DIR] [--count 200] [--seed 9000] [--geonet PATH] [--refine PATH] [--no-fine --tag T]

On the held-out photographic set of ``bench/bench_photographic.py`` (the same scenes,
kept in ``--data DIR`` when given), each photo's predicted bodies, as one foreground,
against the true bodies: their IoU, the share of the true pixels found (recall) and the
share of the predicted pixels on a true body (precision), grouped by the scene's layout
(tabletop, product shot, backdrop, checker floor), framing (close, normal, small) and
family. An empty photo counts as IoU 1 when nothing is found. It tells a class mistake
(bench_photographic's per-class IoU) from an object missed or background taken.
Writes bench/results/layouts.json (layouts-T.json with --tag) and prints the Markdown table.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_photographic import RESULTS, _scenes

from autosweep_cad.errors import NothingFoundError
from recognition.masks import load_photo
from recognition.synth.engine import SynthConfig, scene_masks
from recognition.vision.scales import FINE_SIDE
from recognition.vision.segment import Segmenter


def scene_row(d: Path, seg: Segmenter) -> dict:
    """One photo: its layout, framing and family, and the foreground IoU, recall and
    precision of the predicted bodies."""
    meta = json.loads((d / "scene.json").read_text())
    true = [m for c, m in scene_masks(d) if c.is_body]
    photo = load_photo(d / "image.jpg")
    gt = np.any(true, axis=0) if true else np.zeros(photo.shape[:2], bool)
    try:
        found = seg(photo).masks
        pred = found.union(found.bodies)
    except NothingFoundError:
        pred = np.zeros_like(gt)
    inter, union = int((gt & pred).sum()), int((gt | pred).sum())
    view = meta["view"]
    return {
        "scene": d.name,
        "layout": view.get("layout", "default"),
        "framing": view.get("framing", "normal"),
        "empty": bool(view.get("empty", False)),
        "family": meta["family"],
        "iou": inter / union if union else 1.0,
        "recall": inter / gt.sum() if gt.any() else None,
        "precision": inter / pred.sum() if pred.any() else None,
    }


def grouped(rows: list[dict], key: str) -> dict[str, dict]:
    """Mean IoU, recall and precision per value of ``key`` (recall and precision over
    the photos where they are defined)."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[str(r[key])].append(r)
    out = {}
    for name, rs in sorted(groups.items()):
        rec = [r["recall"] for r in rs if r["recall"] is not None]
        prec = [r["precision"] for r in rs if r["precision"] is not None]
        out[name] = {
            "photos": len(rs),
            "iou": round(float(np.mean([r["iou"] for r in rs])), 3),
            "recall": round(float(np.mean(rec)), 3) if rec else None,
            "precision": round(float(np.mean(prec)), 3) if prec else None,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None, help="the generated sets (as bench_photographic's --data)")
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=9000)
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    ap.add_argument("--geonet", type=Path, default=None)
    ap.add_argument("--refine", type=Path, default=None)
    ap.add_argument("--no-fine", action="store_true", help="stage 1 without its fine pass for small objects")
    ap.add_argument("--tag", default="", help="suffix of the result file")
    args = ap.parse_args()
    seg = Segmenter(geonet=args.geonet, refine=args.refine, fine_side=None if args.no_fine else FINE_SIDE)
    cfg = SynthConfig(args.count, args.seed, style="photographic", photos=str(args.photos))
    with tempfile.TemporaryDirectory() as tmp:
        sets = args.data or Path(tmp)
        rows = [scene_row(d, seg) for d in _scenes(cfg, sets / f"photo_{args.count}_{args.seed}")]
    out = {
        "set": f"autosweep synth {args.count} --seed {args.seed} --style photographic",
        "geonet": str(args.geonet or "shipped"),
        "refine": str(args.refine or "shipped"),
        "fine_pass": not args.no_fine,
        "all": grouped([{**r, "all": "all"} for r in rows], "all")["all"],
        **{key: grouped(rows, key) for key in ("layout", "framing", "empty", "family")},
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"layouts{'-' + args.tag if args.tag else ''}.json").write_text(json.dumps(out, indent=1) + "\n")
    print("| group | photos | foreground IoU | recall | precision |")
    print("|---|---:|---:|---:|---:|")
    groups = [("all", out["all"])] + [
        (f"{key} {n}", g) for key in ("layout", "framing", "empty") for n, g in out[key].items()
    ]
    for name, g in groups:
        print(f"| {name} | {g['photos']} | {g['iou']:.3f} | {g['recall'] or '-'} | {g['precision'] or '-'} |")


if __name__ == "__main__":
    main()
