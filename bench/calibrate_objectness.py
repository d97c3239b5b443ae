"""Fit the objectness model on synthetic scenes and choose its threshold on held-out ones.

    python bench/calibrate_objectness.py [--data data/objectness] [--photos data/photos]

The sets are generated into ``--data`` (kept there and resumed; 256 px; the photographic
ones need the photo library, ``python -m recognition.synth.library``):

* fitting: ``autosweep synth 800 --seed 41000 --style photographic``, ``400 --seed 42000``
  and ``200 --seed 43000 --busy``;
* choosing the threshold: ``autosweep synth 200 --seed 44000 --style photographic`` and
  ``150 --seed 45000``.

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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from logistic import auc, fit, predict

from autosweep_cad.errors import NothingFoundError
from recognition.masks import load_photo
from recognition.metrics import ON_OBJECT, MaskScores, on_object
from recognition.synth.engine import SynthConfig, generate, scene_masks
from recognition.vision.objectness import FEATURES, Objectness, proposal_features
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


def _scenes(root: Path, name: str, spec: dict, photos: Path) -> list[Path]:
    cfg = SynthConfig(photos=str(photos), **spec)
    generate(cfg, root / name, progress=False)
    return sorted(p for p in (root / name).glob("scene_*") if (p / "scene.json").is_file())


def _rows(seg: Segmenter, scene: Path):
    """(proposals, their features, on-object labels, true masks) of one scene."""
    found = seg.proposals(load_photo(scene / "image.jpg"))
    true = scene_masks(scene)
    objects = np.logical_or.reduce([m for _, m in true]) if true else np.zeros(found.shape, bool)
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


def _held_out(seg: Segmenter, scenes: list[Path], model: Objectness) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """Scores per threshold, and (network score, objectness, label) per instance."""
    grid = {t: MaskScores() for t in THRESHOLDS}
    raw, obj, lab = [], [], []
    for scene in scenes:
        found, feats, labels, true = _rows(seg, scene)
        p_obj = [model(f) if f else 0.0 for f in feats]
        raw += [s for (_, s, _), f in zip(found.probs, feats, strict=True) if f]
        obj += [p for p, f in zip(p_obj, feats, strict=True) if f]
        lab += [y for y, f in zip(labels, feats, strict=True) if f]
        for t, scores in grid.items():
            kept = [pr for pr, p in zip(found.probs, p_obj, strict=True) if p >= t]
            try:
                s = seg.finish(found, kept)
                pred = [(i.cls, i.mask, s.scores[i.name]) for i in s.masks.instances]
            except NothingFoundError:  # the run says "no part found" and writes nothing
                pred = []
            scores.add(true, pred)
    summary = {t: {k: round(v, 4) for k, v in s.summary().items()} for t, s in grid.items()}
    return summary, np.array(raw), np.array(obj), np.array(lab, bool)


def _choose(grids: dict) -> float:
    """The threshold with the best mean IoU averaged over the held-out sets, among those
    that leave the default-style set's mean IoU and AP@0.7 no lower than the network
    alone gives (issue 15: the default style no worse than before)."""
    alone = grids["held_out_default"][0.0]
    allowed = [
        t
        for t in THRESHOLDS
        if grids["held_out_default"][t]["iou_mean"] >= alone["iou_mean"]
        and grids["held_out_default"][t]["ap70_mean"] >= alone["ap70_mean"]
    ]
    return max(allowed, key=lambda t: (np.mean([g[t]["iou_mean"] for g in grids.values()]), t))


def _commit() -> str:
    run = lambda *a: subprocess.run(["git", *a], capture_output=True, text=True, cwd=ROOT).stdout.strip()  # noqa: E731
    dirty = run("status", "--porcelain", "--", "recognition", "autosweep_cad")
    return run("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "objectness")
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    args = ap.parse_args()
    seg = Segmenter(objectness=False)
    fit_sets = [_scenes(args.data, n, s, args.photos) for n, s in FIT_SETS.items()]
    x, y = _fit_rows(seg, fit_sets)
    w = fit(x, y.astype(float))
    weights = {"bias": float(w[0]), **{k: float(v) for k, v in zip(FEATURES, w[1:], strict=True)}}
    report: dict = {"fit_rows": len(y), "fit_on_object": int(y.sum()), "fit_auc": round(auc(predict(w, x), y), 4)}
    grids = {}
    for name, spec in HELD_OUT_SETS.items():
        scenes = _scenes(args.data, name, spec, args.photos)
        grid, raw, obj, lab = _held_out(seg, scenes, Objectness(weights, 0.0))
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
    shipped = {
        "provenance": {
            "command": "python bench/calibrate_objectness.py",
            "commit": _commit(),
            "fit_sets": [_describe(s) for s in FIT_SETS.values()],
            "held_out_sets": [_describe(s) for s in HELD_OUT_SETS.values()],
            "label": f"an instance is on an object when >= {ON_OBJECT} of its pixels lie on a true instance",
            "threshold": "the best mean mask IoU averaged over the held-out sets, of "
            + str(list(THRESHOLDS))
            + ", among those leaving the held-out default set's mean IoU and AP@0.7 no lower than at 0",
            "held_out": {
                n: {k: v for k, v in r.items() if k != "by_threshold"} for n, r in report.items() if n in grids
            },
        },
        "weights": weights,
        "threshold": best,
    }
    (ROOT / "recognition" / "vision" / "objectness.json").write_text(json.dumps(shipped, indent=1) + "\n")
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "objectness.json").write_text(json.dumps(report, indent=1) + "\n")
    _print(report, best)


def _print(report: dict, best: float) -> None:
    print(f"fitted on {report['fit_rows']} instances ({report['fit_on_object']} on objects); threshold {best}")
    print("| set | threshold | mean IoU | AP@0.5 | AP@0.7 | AP@0.9 | false parts per photo |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in HELD_OUT_SETS:
        r = report[name]
        print(f"<!-- {name}: AUC network score {r['auc_network_score']}, objectness {r['auc_objectness']} -->")
        for t, g in r["by_threshold"].items():
            mark = " (shipped)" if float(t) == best else ""
            print(
                f"| {r['set']} | {t}{mark} | {g['iou_mean']:.3f} | {g['ap50_mean']:.3f} | {g['ap70_mean']:.3f} | "
                f"{g['ap90_mean']:.3f} | {g['false_parts_per_photo']:.2f} |"
            )


if __name__ == "__main__":
    main()
