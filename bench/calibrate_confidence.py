"""Calibrate the run's confidences on synthetic scenes, and measure them on held-out ones.

    python bench/calibrate_confidence.py [--count 150] [--seed 7100] [--test-seed 7300]

Both sets are generated here (``autosweep synth COUNT --seed SEED``, plus half as many
``--busy`` scenes, so close-ups and second objects are in; 256 px, in a temporary folder).
Each scene runs as ``autosweep run`` would: the shipped GeoNet, the modeling stage with
the trajectory LeNet and an estimated focal length. Labels come from the scene's truth:

* a part is good when its silhouette matches the true part it covers (visible masks of
  one part, body and caps) with IoU >= 0.7;
* a model is good when its silhouette matches the true objects' masks with IoU >= 0.8.

Two logistic models (autosweep_cad/pipeline/confidence.py names their features) are fitted
on the calibration set by Newton's method with a small ridge, and written with their
provenance to autosweep_cad/pipeline/confidence.json. The held-out set gives the area under
the ROC curve and the Brier score of each, written to bench/results/confidence.json and
printed as the table the README quotes, with the weights shipped before scored on the same
held-out parts and models (``held_out_before``), so that a refit after a change upstream
is weighed against what it replaces. The real photos are never used.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from logistic import auc, fit, predict

from autosweep_cad.errors import NothingFoundError
from autosweep_cad.pipeline.confidence import MODEL_FEATURES, PART_FEATURES, model_features, part_features
from autosweep_cad.pipeline.preview import part_silhouettes
from autosweep_cad.pipeline.run import segmenter, trajectory_classifier
from recognition.masks import load_photo
from recognition.metrics import mask_iou
from recognition.modeling import model_from_masks
from recognition.synth.engine import SynthConfig, generate

PART_GOOD_IOU = 0.7
MODEL_GOOD_IOU = 0.8


def _truth(scene: Path) -> dict[str, np.ndarray]:
    """The scene's true visible masks, one union per annotated part."""
    from PIL import Image

    meta = json.loads((scene / "scene.json").read_text())
    parts: dict[str, np.ndarray] = {}
    for e in meta["instances"]:
        if e["file"]:
            m = np.asarray(Image.open(scene / e["file"])) >= 128
            parts[e["part"]] = parts.get(e["part"], np.zeros_like(m)) | m
    return parts


def _rows(folder: Path) -> tuple[list, list]:
    """Per part (features, good) and per model (part silhouettes, masks, sources, features, good) of a set."""
    seg, classifier = segmenter(), trajectory_classifier()
    part_rows, models = [], []
    for scene in sorted(folder.glob("scene_*")):
        image = load_photo(next(scene.glob("image.*")))
        try:
            s = seg(image)
            res = model_from_masks(s.masks, classifier=classifier)
        except NothingFoundError:  # no part found: no model to trust or distrust
            continue
        truth = _truth(scene)
        sil = part_silhouettes(res.graph)
        feats = part_features(res.graph, s.masks, res.sources, s.scores, sil)
        for name, f in feats.items():
            best = max((mask_iou(sil[name], t) for t in truth.values()), default=0.0)
            part_rows.append((f, best >= PART_GOOD_IOU))
        union = np.logical_or.reduce(list(truth.values())) if truth else np.zeros(s.masks.union().shape, bool)
        good = mask_iou(np.logical_or.reduce(list(sil.values())), union) >= MODEL_GOOD_IOU
        models.append((sil, s.masks, res.sources, feats, good))
    return part_rows, models


def _model_x(models: list, wp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for sil, masks, sources, feats, good in models:
        parts = {n: float(predict(wp, np.array([[f[k] for k in PART_FEATURES]]))[0]) for n, f in feats.items()}
        mf = model_features(masks, parts, sources, sil)
        xs.append([mf[k] for k in MODEL_FEATURES])
        ys.append(good)
    return np.array(xs, float), np.array(ys, bool)


def _shipped() -> tuple[np.ndarray, np.ndarray]:
    """The part and model weights shipped now, as ``fit`` returns them."""
    cal = json.loads((ROOT / "autosweep_cad" / "pipeline" / "confidence.json").read_text())
    part, model = cal["part"]["weights"], cal["model"]["weights"]
    return (
        np.array([part["bias"], *(part[k] for k in PART_FEATURES)]),
        np.array([model["bias"], *(model[k] for k in MODEL_FEATURES)]),
    )


def _scores(prow: list, models: list, wp: np.ndarray, wm: np.ndarray) -> dict:
    """AUC and Brier score of part weights ``wp`` and model weights ``wm`` on a set's rows."""
    x = np.array([[f[k] for k in PART_FEATURES] for f, _ in prow], float)
    y = np.array([g for _, g in prow], bool)
    mxs, mys = _model_x(models, wp)
    pp, pm = predict(wp, x), predict(wm, mxs)
    return {
        "parts": len(y),
        "parts_good": int(y.sum()),
        "part_auc": round(auc(pp, y), 3),
        "part_brier": round(float(np.mean((pp - y) ** 2)), 3),
        "models": len(mys),
        "models_good": int(mys.sum()),
        "model_auc": round(auc(pm, mys), 3),
        "model_brier": round(float(np.mean((pm - mys) ** 2)), 3),
        "low_confidence_share_of_bad": round(float(np.mean(pm[~mys] < 0.5)), 3) if (~mys).any() else None,
        "low_confidence_share_of_good": round(float(np.mean(pm[mys] < 0.5)), 3) if mys.any() else None,
    }


def _make_set(root: Path, count: int, seed: int) -> Path:
    generate(SynthConfig(count=count, seed=seed, size=256), root / "default", progress=False)
    generate(SynthConfig(count=count // 2, seed=seed + 50, size=256, busy=True), root / "busy", progress=False)
    return root


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=150)
    ap.add_argument("--seed", type=int, default=7100)
    ap.add_argument("--test-seed", type=int, default=7300)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sets = {}
        for name, seed in (("calibration", args.seed), ("held_out", args.test_seed)):
            root = _make_set(Path(tmp) / name, args.count, seed)
            rows = [_rows(root / "default"), _rows(root / "busy")]
            sets[name] = (rows[0][0] + rows[1][0], rows[0][1] + rows[1][1])
    px = np.array([[f[k] for k in PART_FEATURES] for f, _ in sets["calibration"][0]], float)
    py = np.array([g for _, g in sets["calibration"][0]], bool)
    wp = fit(px, py.astype(float))
    mx, my = _model_x(sets["calibration"][1], wp)
    wm = fit(mx, my.astype(float))
    report = {name: _scores(prow, models, wp, wm) for name, (prow, models) in sets.items()}
    report["held_out_before"] = _scores(*sets["held_out"], *_shipped())
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--", "autosweep_cad", "recognition"], capture_output=True, text=True, cwd=ROOT
    ).stdout
    commit += "+dirty" if dirty.strip() else ""
    cal = {
        "provenance": {
            "command": f"python bench/calibrate_confidence.py --count {args.count} --seed {args.seed} --test-seed {args.test_seed}",
            "commit": commit,
            "sets": f"autosweep synth {args.count} --seed S --size 256, plus {args.count // 2} --busy at seed S+50; S = {args.seed} (calibration), {args.test_seed} (held out)",
            "labels": f"part good: silhouette IoU >= {PART_GOOD_IOU} with the true part; model good: silhouette IoU >= {MODEL_GOOD_IOU} with the true objects",
            "held_out": report["held_out"],
        },
        "part": {"weights": {"bias": float(wp[0]), **{k: float(v) for k, v in zip(PART_FEATURES, wp[1:])}}},
        "model": {"weights": {"bias": float(wm[0]), **{k: float(v) for k, v in zip(MODEL_FEATURES, wm[1:])}}},
    }
    (ROOT / "autosweep_cad" / "pipeline" / "confidence.json").write_text(json.dumps(cal, indent=1) + "\n")
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "confidence.json").write_text(json.dumps(report, indent=1) + "\n")
    print(
        "| set | parts (good) | part AUC | part Brier | models (good) | model AUC | model Brier | bad models flagged < 0.5 | good models flagged |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, r in report.items():
        print(
            f"| {name} | {r['parts']} ({r['parts_good']}) | {r['part_auc']:.3f} | {r['part_brier']:.3f} | {r['models']} ({r['models_good']}) | {r['model_auc']:.3f} | {r['model_brier']:.3f} | {r['low_confidence_share_of_bad']} | {r['low_confidence_share_of_good']} |"
        )


if __name__ == "__main__":
    main()
