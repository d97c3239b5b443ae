"""Fit the objectness model on synthetic scenes and choose its threshold on held-out ones.

    python bench/calibrate_objectness.py [--data data/objectness] [--photos data/photos]
        [--sizes 256,640] [--looks 0.1]

The sets are generated into ``--data`` (kept there and resumed; the photographic ones
need the photo library, ``python -m recognition.synth.library``). At 256 px:

* fitting: ``autosweep synth 800 --seed 41000 --style photographic``, ``400 --seed 42000``
  and ``200 --seed 43000 --busy``;
* choosing the threshold: ``autosweep synth 200 --seed 44000 --style photographic`` and
  ``150 --seed 45000``.

With ``--sizes 256,640`` the same fitting sets are also rendered at 640 px, the size of
ordinary photos (folders ``NAME_640``), and the threshold is also scored on the 640-px
held-out sets the looks are chosen on (:data:`HELD_OUT_640`: ``autosweep synth 300 --seed
46000 --size 640 --style photographic`` and ``200 --seed 47000 --size 640``). With
``--looks SCORE`` the proposals include the looks at objects apart
(:mod:`recognition.vision.looks`; they run on the 640-px scenes only), whose groups are
chosen by the objectness model shipped when the calibration starts.

No network was trained on these seeds. Each scene runs through the shipped GeoNet and
its refinement (:meth:`~recognition.vision.segment.Segmenter.proposals`); every refined
instance is a row of :data:`~recognition.vision.objectness.FEATURES`, labelled by the
scene's truth as the false-parts metric counts it: on an object when at least half its
pixels lie on a true instance. A logistic model (``bench/logistic.py``) is fitted on the
fitting sets. On the held-out sets every threshold of a grid is scored the way the
benchmarks score (mean mask IoU, AP, false parts per photo); the threshold with the best
mean IoU averaged over the two held-out sets, among those that leave the default-style
set's mean IoU and AP@0.7 no lower than the network alone, is shipped. The real photos
are never used.

Writes ``recognition/vision/objectness.json`` (weights, threshold, provenance) and
``bench/results/objectness.json`` (the grid), and prints the table the README quotes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from logistic import auc, fit, predict

from autosweep_cad.errors import NothingFoundError
from recognition.masks import load_photo
from recognition.metrics import ON_OBJECT, MaskScores, on_object
from recognition.synth.engine import SynthConfig, generate, scene_masks
from recognition.vision.objectness import FEATURES, Objectness, proposal_features, shipped_objectness
from recognition.vision.segment import Segmenter

FIT_SETS = {
    "fit_photographic": dict(count=800, seed=41000, style="photographic"),
    "fit_default": dict(count=400, seed=42000),
    "fit_busy": dict(count=200, seed=43000, busy=True),
}
HELD_OUT_SETS = {
    "held_out_photographic": dict(count=200, seed=44000, style="photographic"),
    "held_out_default": dict(count=150, seed=45000),
}
#: The held-out sets at an ordinary photo's size, under ``--data`` in NAME_640 (the looks
#: are chosen on them too, ``bench/calibrate_looks.py``).
HELD_OUT_640 = {
    "held_out_photographic": dict(count=300, seed=46000, size=640, style="photographic"),
    "held_out_default": dict(count=200, seed=47000, size=640),
}
#: 0.0 keeps every instance: the network alone.
THRESHOLDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)


def _describe(spec: dict) -> str:
    extra = (" --style photographic" if spec.get("style") else "") + (" --busy" if spec.get("busy") else "")
    extra += f" --size {spec['size']}" if spec.get("size") else ""
    return f"autosweep synth {spec['count']} --seed {spec['seed']}{extra}"


def held_out_cells(sets: dict[str, dict]) -> str:
    """A Markdown row's cells for one setting scored on the held-out sets: mean IoU,
    AP@0.7 and false parts per photo, photographic then default (the calibrations of
    the second look and the fine pass print their grids with it)."""
    p, d = sets["held_out_photographic"], sets["held_out_default"]
    return (
        f"{p['iou_mean']:.3f} | {p['ap70_mean']:.3f} | {p['false_parts_per_photo']:.2f}"
        f" | {d['iou_mean']:.3f} | {d['ap70_mean']:.3f} | {d['false_parts_per_photo']:.2f} |"
    )


def sets_at(sizes: list[int]) -> tuple[dict[str, dict], dict[str, dict]]:
    """The fitting and held-out sets (folder name: spec) for these photo sizes."""
    fits, held = {}, {}
    for size in sizes:
        at = "" if size == 256 else f"_{size}"
        fits |= {f"{n}{at}": (s if size == 256 else {**s, "size": size}) for n, s in FIT_SETS.items()}
        if size == 256:
            held |= HELD_OUT_SETS
        elif size == 640:
            held |= {f"{n}_640": s for n, s in HELD_OUT_640.items()}
        else:
            raise SystemExit(f"calibrate_objectness: no held-out sets at {size} px (256 or 640)")
    return fits, held


def _scenes(root: Path, name: str, spec: dict, photos: Path) -> list[Path]:
    cfg = SynthConfig(photos=str(photos), **spec)
    generate(cfg, root / name, progress=False)
    return sorted(p for p in (root / name).glob("scene_*") if (p / "scene.json").is_file())


def _rows(seg: Segmenter, scene: Path):
    """(proposals, their features, on-object labels, true masks) of one scene."""
    found = seg.proposals(load_photo(scene / "image.jpg"))
    true = scene_masks(scene)
    objects = np.logical_or.reduce([m for _, m in true]) if true else np.zeros(found.shape, bool)
    # The proposals are at the working resolution, which a photo over 512 px is shrunk to.
    work = found.work.shape[:2]
    if objects.shape != work:
        objects = cv2.resize(objects.astype(np.uint8), (work[1], work[0]), interpolation=cv2.INTER_NEAREST) > 0
    feats = proposal_features(found.probs, found.work, found.maps) if found.probs else []
    labels = [on_object(p >= 0.5, objects) for _, _, p in found.probs]
    return found, feats, labels, true


def _matrix(feats: list) -> np.ndarray:
    return np.array([[f[k] for k in FEATURES] for f in feats], float).reshape(-1, len(FEATURES))


def _fit_rows(seg: Segmenter, sets: list[list[Path]]) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for scenes in sets:
        for scene in scenes:
            _, feats, labels, _ = _rows(seg, scene)
            xs += [f for f in feats if f]
            ys += [y for f, y in zip(feats, labels, strict=True) if f]
    return _matrix(xs), np.array(ys, bool)


def _predicted(seg: Segmenter, found, kept: list) -> list:
    """What the run makes of the kept proposals, as the metrics take it."""
    try:
        s = seg.finish(found, kept)
    except NothingFoundError:  # the run says "no part found" and writes nothing
        return []
    return [(i.cls, i.mask, s.scores[i.name]) for i in s.masks.instances]


def _held_out(
    seg: Segmenter, scenes: list[Path], model: Objectness, shipped: Objectness
) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """Scores per threshold of ``model``, and of the ``shipped`` model at its own threshold
    (key ``"shipped"``) on the same proposals; and (network score, objectness, label)
    per instance."""
    grid: dict = {t: MaskScores() for t in THRESHOLDS} | {SHIPPED: MaskScores()}
    raw, obj, lab = [], [], []
    for scene in scenes:
        found, feats, labels, true = _rows(seg, scene)
        p_obj = [model(f) if f else 0.0 for f in feats]
        raw += [s for (_, s, _), f in zip(found.probs, feats, strict=True) if f]
        obj += [p for p, f in zip(p_obj, feats, strict=True) if f]
        lab += [y for y, f in zip(labels, feats, strict=True) if f]
        for t in THRESHOLDS:
            kept = [pr for pr, p in zip(found.probs, p_obj, strict=True) if p >= t]
            grid[t].add(true, _predicted(seg, found, kept))
        kept = [pr for pr, f in zip(found.probs, feats, strict=True) if f and shipped(f) >= shipped.threshold]
        grid[SHIPPED].add(true, _predicted(seg, found, kept))
    summary = {t: {k: round(v, 4) for k, v in s.summary().items()} for t, s in grid.items()}
    return summary, np.array(raw), np.array(obj), np.array(lab, bool)


#: The key of the shipped model's scores in a held-out grid.
SHIPPED = "shipped"


def _choose(grids: dict) -> float | None:
    """The threshold with the best mean IoU averaged over the held-out sets, among those
    that leave every default-style set's mean IoU and AP@0.7 no lower than the network
    alone gives (issue 15: the default style no worse than before), and that are a fair
    replacement for the shipped model: no set with more false parts per photo, and no
    default-style set with a lower AP@0.7, than it gives on the same proposals. None
    when no threshold is."""
    defaults = [g for name, g in grids.items() if name.startswith("held_out_default")]
    allowed = [
        t
        for t in THRESHOLDS
        if all(g[t]["iou_mean"] >= g[0.0]["iou_mean"] and g[t]["ap70_mean"] >= g[0.0]["ap70_mean"] for g in defaults)
        and all(g[t]["ap70_mean"] >= g[SHIPPED]["ap70_mean"] for g in defaults)
        and all(g[t]["false_parts_per_photo"] <= g[SHIPPED]["false_parts_per_photo"] for g in grids.values())
    ]
    return max(allowed, key=lambda t: (np.mean([g[t]["iou_mean"] for g in grids.values()]), t), default=None)


def _commit() -> str:
    run = lambda *a: subprocess.run(["git", *a], capture_output=True, text=True, cwd=ROOT).stdout.strip()  # noqa: E731
    dirty = run("status", "--porcelain", "--", "recognition", "autosweep_cad")
    return run("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "objectness")
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    ap.add_argument("--sizes", default="256", help="photo sizes to fit and score at: 256 or 256,640")
    ap.add_argument("--looks", type=float, default=None, help="with the looks at objects apart from this score")
    args = ap.parse_args()
    fit_specs, held_specs = sets_at([int(v) for v in args.sizes.split(",")])
    # The looks choose their groups with an objectness model: the one shipped now.
    seg = Segmenter(objectness=False) if args.looks is None else Segmenter(looks=args.looks)
    before = shipped_objectness()  # the model a new one must be a fair replacement for
    fit_sets = [_scenes(args.data, n, s, args.photos) for n, s in fit_specs.items()]
    x, y = _fit_rows(seg, fit_sets)
    w = fit(x, y.astype(float))
    weights = {"bias": float(w[0]), **{k: float(v) for k, v in zip(FEATURES, w[1:], strict=True)}}
    report: dict = {"fit_rows": len(y), "fit_on_object": int(y.sum()), "fit_auc": round(auc(predict(w, x), y), 4)}
    grids = {}
    for name, spec in held_specs.items():
        scenes = _scenes(args.data, name, spec, args.photos)
        grid, raw, obj, lab = _held_out(seg, scenes, Objectness(weights, 0.0), before)
        grids[name] = grid
        report[name] = {
            "set": _describe(spec),
            "instances": len(lab),
            "on_object": int(lab.sum()),
            "auc_network_score": round(auc(raw, lab), 4),
            "auc_objectness": round(auc(obj, lab), 4),
            "by_threshold": {str(t): g for t, g in grid.items()},
        }
    best = _choose(grids)
    report["threshold"] = best
    report["shipped_before"] = {"threshold": before.threshold}
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "objectness.json").write_text(json.dumps(report, indent=1) + "\n")
    _print(report, best, held_specs)
    if best is None:
        print("no threshold is a fair replacement for the shipped model; recognition/vision/objectness.json kept")
        return
    flags = ("" if args.sizes == "256" else f" --sizes {args.sizes}") + (
        "" if args.looks is None else f" --looks {args.looks}"
    )
    shipped = {
        "provenance": {
            "command": "python bench/calibrate_objectness.py" + flags,
            "commit": _commit(),
            "fit_sets": [_describe(s) for s in fit_specs.values()],
            "held_out_sets": [_describe(s) for s in held_specs.values()],
            "label": f"an instance is on an object when >= {ON_OBJECT} of its pixels lie on a true instance",
            "threshold": "the best mean mask IoU averaged over the held-out sets, of "
            + str(list(THRESHOLDS))
            + ", among those leaving each held-out default set's mean IoU and AP@0.7 no lower than at 0"
            + ", and no set with more false parts per photo, nor a default set with a lower AP@0.7, than the"
            + " model shipped before gave on the same proposals",
            "held_out": {
                n: {k: v for k, v in r.items() if k != "by_threshold"} for n, r in report.items() if n in grids
            },
        },
        "weights": weights,
        "threshold": best,
    }
    (ROOT / "recognition" / "vision" / "objectness.json").write_text(json.dumps(shipped, indent=1) + "\n")


def _print(report: dict, best: float | None, held_specs: dict) -> None:
    print(f"fitted on {report['fit_rows']} instances ({report['fit_on_object']} on objects); threshold {best}")
    print("| set | threshold | mean IoU | AP@0.5 | AP@0.7 | AP@0.9 | false parts per photo |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in held_specs:
        r = report[name]
        print(f"<!-- {name}: AUC network score {r['auc_network_score']}, objectness {r['auc_objectness']} -->")
        for t, g in r["by_threshold"].items():
            mark = " (chosen)" if t != SHIPPED and float(t) == best else ""
            label = f"model shipped before, at {report['shipped_before']['threshold']}" if t == SHIPPED else t
            print(
                f"| {r['set']} | {label}{mark} | {g['iou_mean']:.3f} | {g['ap50_mean']:.3f} | {g['ap70_mean']:.3f} | "
                f"{g['ap90_mean']:.3f} | {g['false_parts_per_photo']:.2f} |"
            )


if __name__ == "__main__":
    main()
