"""Benchmark: the modeling stage (masks -> part graph) against ground truth.

    python bench/bench_modeling.py [--count 90] [--seed 101] [--real ../shared/dev-real]

Generates a fixed, seeded synthetic set with `autosweep synth` (clutter included, in a
temporary folder, not committed), runs `model_from_masks` on every scene's true masks
with the focal length given and estimated, and scores per evaluation group:

* silhouette IoU: the model projected through its own camera vs the union of the masks;
* 3D error: symmetric mean Chamfer-L1 between model and true surfaces in the camera
  frame, after the one best scale about the camera centre, over the true bounding-box
  diagonal;
* focal error |f - f_true| / f_true (estimated runs);
* modeling seconds per part.

Real photos (`--real`, evaluation only) get the silhouette IoU against their masks.
Writes bench/results/modeling.json and prints the Markdown tables quoted in the README.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from autosweep_cad.errors import AutosweepError
from autosweep_cad.graph import PartGraph, load_graph
from recognition.masks import load_photo, read_masks
from recognition.modeling import model_from_masks
from recognition.preview import graph_mesh, model_silhouette
from recognition.render import world_to_camera
from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results" / "modeling.json"
SAMPLES = 4000


def surface_samples(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Area-weighted random points on a triangle mesh."""
    t = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    tt = t[pick]
    return tt[:, 0] + u[:, None] * (tt[:, 1] - tt[:, 0]) + v[:, None] * (tt[:, 2] - tt[:, 0])


def chamfer_l1(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    return 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def error_3d(model: PartGraph, true_pts: np.ndarray, rng: np.random.Generator) -> float:
    """Chamfer-L1 after the best scale about the camera centre, over the true diagonal."""
    mesh = graph_mesh(model)
    cam_v = world_to_camera(mesh.vertices, model.camera.world_from_camera)
    pts = surface_samples(cam_v, mesh.faces, SAMPLES, rng)
    s0 = float(np.median(true_pts[:, 2]) / np.median(pts[:, 2]))
    lo, hi = 0.7 * s0, 1.4 * s0
    g = (math.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = chamfer_l1(a * pts, true_pts), chamfer_l1(b * pts, true_pts)
    for _ in range(18):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = chamfer_l1(a * pts, true_pts)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = chamfer_l1(b * pts, true_pts)
    diag = float(np.linalg.norm(true_pts.max(axis=0) - true_pts.min(axis=0)))
    return min(fa, fb) / diag


def silhouette_iou(model: PartGraph, union: np.ndarray) -> float:
    sil = model_silhouette(model)
    return float((sil & union).sum() / max((sil | union).sum(), 1))


def score_scene(d: Path, rng: np.random.Generator) -> dict:
    meta = json.loads((d / "scene.json").read_text())
    truth = load_graph(d / "parts.json")
    gt = np.load(d / "gt.npz")
    true_pts = surface_samples(gt["vertices"].astype(float), gt["faces"], SAMPLES, rng)
    row = {"scene": d.name, "group": meta["group"], "family": meta["family"], "style": meta["style"]}
    try:
        masks = read_masks(d / "masks")
    except AutosweepError as err:
        return {**row, "error": str(err)}
    union = np.zeros((masks.height, masks.width), dtype=bool)
    for inst in masks.instances:
        union |= inst.mask
    for mode, focal in (("given", truth.camera.fx), ("estimated", None)):
        t0 = time.perf_counter()
        try:
            res = model_from_masks(masks, focal_px=focal)
        except AutosweepError as err:
            row[mode] = {"error": str(err)}
            continue
        dt = time.perf_counter() - t0
        row[mode] = {
            "iou": silhouette_iou(res.graph, union),
            "err3d": error_3d(res.graph, true_pts, rng),
            "focal_err": abs(res.focal_px - truth.camera.fx) / truth.camera.fx,
            "seconds": dt,
            "parts": len(res.graph.parts),
            "s_per_part": dt / max(len(res.graph.parts), 1),
        }
    return row


def summarize(rows: list[dict], mode: str) -> dict[str, dict]:
    groups: dict[str, list[dict]] = defaultdict(list)
    failures: dict[str, int] = defaultdict(int)
    for r in rows:
        m = r.get(mode)
        if not m or "error" in m:
            failures[r["group"]] += 1
            failures["all"] += 1
            continue
        groups[r["group"]].append(m)
        groups["all"].append(m)
    out = {}
    for g in sorted(groups, key=lambda x: (x == "all", x)):
        ms = groups[g]
        out[g] = {
            "scenes": len(ms) + failures[g],
            "failed": failures[g],
            "iou_mean": statistics.mean(m["iou"] for m in ms),
            "err3d_median": statistics.median(m["err3d"] for m in ms),
            "err3d_mean": statistics.mean(m["err3d"] for m in ms),
            "focal_err_median": statistics.median(m["focal_err"] for m in ms),
            "s_per_part_median": statistics.median(m["s_per_part"] for m in ms),
        }
    return out


def score_real(root: Path) -> list[dict]:
    rows = []
    for d in sorted(p for p in root.iterdir() if (p / "masks").is_dir()):
        photo = load_photo(d / "image.jpg")
        masks = read_masks(d / "masks", shape=photo.shape[:2])
        union = np.zeros((masks.height, masks.width), dtype=bool)
        for inst in masks.instances:
            union |= inst.mask
        t0 = time.perf_counter()
        res = model_from_masks(masks)
        rows.append({"photo": d.name, "iou": silhouette_iou(res.graph, union), "seconds": time.perf_counter() - t0, "parts": len(res.graph.parts)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=90)
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "dev-real")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        generate(SynthConfig(count=args.count, seed=args.seed, size=256), Path(tmp), progress=False)
        rows = [score_scene(d, rng) for d in sorted(Path(tmp).glob("scene_*"))]
    real = score_real(args.real) if args.real.is_dir() else []
    result = {
        "set": f"autosweep synth {args.count} --seed {args.seed} --size 256",
        "given": summarize(rows, "given"),
        "estimated": summarize(rows, "estimated"),
        "real": real,
        "rows": rows,
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1) + "\n")
    for mode in ("given", "estimated"):
        print(f"\nfocal {mode}:\n")
        print("| group | scenes | failed | silhouette IoU | 3D error median | 3D error mean | focal error median | s/part |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for g, s in result[mode].items():
            print(f"| {g} | {s['scenes']} | {s['failed']} | {s['iou_mean']:.3f} | {100 * s['err3d_median']:.2f}% | {100 * s['err3d_mean']:.2f}% | {100 * s['focal_err_median']:.1f}% | {s['s_per_part_median']:.2f} |")
    if real:
        print("\nreal photos (focal estimated):\n")
        print("| photo | silhouette IoU | seconds |")
        print("|---|---:|---:|")
        for r in real:
            print(f"| {r['photo']} | {r['iou']:.3f} | {r['seconds']:.2f} |")


if __name__ == "__main__":
    main()
