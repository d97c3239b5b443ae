"""Benchmark: recognition (GeoNet + refinement + trajectory LeNet) and the automatic run.

    python bench/bench_recognition.py [--count 200] [--seed 3000] [--real ../shared/dev-real]
                                      [--ablation runs] [--skip-time] [--trajectory-count 1000]
                                      [--busy-count 100]

1. Held-out synthetic scenes (`autosweep synth COUNT --seed SEED`, a seed no network saw,
   made in a temporary folder): per-class mask IoU and instance mask AP at 0.5/0.7/0.9
   without refinement, with the shipped refinement, and with each ablation checkpoint
   found under ``--ablation`` (``runs/refine_*/refine.pt``: other inputs, plain convs);
   the trajectory classifier's accuracy on every visible body of the set, and on a
   larger set of its own (``--trajectory-count`` scenes, seed SEED + 500; 0 skips it);
   the shipped network on held-out busy scenes (``--busy-count``, seed SEED + 700,
   ``autosweep synth --busy``: close-ups the frame cuts, a second object; 0 skips it).
2. Real photos (``--real``, evaluation only): body and profile IoU of the predicted masks
   against the given ones, and the silhouette IoU of the fully automatic model; overlays
   go to bench/results/recognition-real/ (not committed: the photos are not ours).
3. Time and memory on this CPU: GeoNet + refinement on a 512-px photo (warm, median of
   10), peak RSS of a fresh process doing that, a warm ``run_photo`` (median of 3) and a
   cold ``autosweep run`` from process start to finished files (median of 3 fresh
   processes; the file cache is warm after the first, as it is for a user's second run).

Writes bench/results/recognition.json and prints the Markdown tables quoted in the README.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
sys.path.insert(0, str(ROOT))

from recognition.masks import MaskClass, load_photo, read_masks
from recognition.metrics import MaskScores, mask_iou
from recognition.synth.engine import SynthConfig, generate, scene_masks
from recognition.vision.segment import Segmenter
from recognition.vision.weights import WEIGHTS_DIR


def score_set(scenes: list[Path], seg: Segmenter) -> dict:
    from autosweep_cad.errors import NothingFoundError

    scores = MaskScores()
    for d in scenes:
        photo = load_photo(d / "image.jpg")
        true = scene_masks(d)
        try:
            s = seg(photo)
            pred = [(i.cls, i.mask, s.scores[i.name]) for i in s.masks.instances]
        except NothingFoundError:
            pred = []
        scores.add(true, pred)
    return {k: round(v, 4) for k, v in scores.summary().items()}


def trajectory_accuracy(scenes: list[Path]) -> dict:
    from autosweep_cad.pipeline.run import trajectory_classifier

    clf = trajectory_classifier()
    right = n = 0
    by_truth = {True: [0, 0], False: [0, 0]}
    for d in scenes:
        meta = json.loads((d / "scene.json").read_text())
        parts = {p["name"]: p for p in json.loads((d / "parts.json").read_text())["parts"]}
        from PIL import Image

        files = {e["file"]: np.asarray(Image.open(d / e["file"])) >= 128 for e in meta["instances"] if e["file"]}
        prof = np.any(
            [m for f, m in files.items() if "_profile_" in f] or [np.zeros(next(iter(files.values())).shape, bool)], 0
        )
        for inst in meta["instances"]:
            if not inst["file"] or not inst["class"].endswith("_body"):
                continue
            body = files[inst["file"]]
            curved = parts[inst["part"]]["trajectory"]["curve"] != "line"
            ok = (clf.p_curved(body, prof) > 0.5) == curved
            right += ok
            n += 1
            by_truth[curved][0] += ok
            by_truth[curved][1] += 1
    return {
        "bodies": n,
        "accuracy": round(right / max(n, 1), 4),
        "straight_accuracy": round(by_truth[False][0] / max(by_truth[False][1], 1), 4),
        "curved_accuracy": round(by_truth[True][0] / max(by_truth[True][1], 1), 4),
        "curved_bodies": by_truth[True][1],
    }


def real_photos(real: Path, out: Path) -> list[dict]:
    from autosweep_cad.pipeline.preview import model_silhouette
    from autosweep_cad.pipeline.run import run_photo, segmenter

    rows = []
    for d in sorted(p for p in real.iterdir() if (p / "masks").is_dir()):
        image = next(p for p in sorted(d.iterdir()) if p.stem == "image")
        photo = load_photo(image)
        given = read_masks(d / "masks", shape=photo.shape[:2])
        row = {"photo": d.name, "size": f"{photo.shape[1]}x{photo.shape[0]}"}
        try:
            seg = segmenter(True)(photo)
            row["body_iou"] = round(mask_iou(seg.masks.union(seg.masks.bodies), given.union(given.bodies)), 4)
            row["profile_iou"] = round(mask_iou(seg.masks.union(seg.masks.profiles), given.union(given.profiles)), 4)
            row["instances"] = {c.value: len(seg.masks.of(c)) for c in MaskClass if seg.masks.of(c)}
            res = run_photo(image, out / d.name)
            truth = given.union()
            row["model_iou"] = round(mask_iou(model_silhouette(res.graph), truth), 4)
            row["parts"] = len(res.graph.parts)
            row["status"] = "ok"
        except Exception as err:
            row.update(status="error", message=f"{type(err).__name__}: {err}")
        rows.append(row)
    return rows


SHIPPED = "refined, objectness (shipped)"

_PEAK = """
import resource, sys, numpy as np, torch
sys.path.insert(0, {root!r})
from recognition.vision.segment import Segmenter
img = np.asarray(__import__('PIL.Image', fromlist=['Image']).open({photo!r}).convert('RGB'))
seg = Segmenter()
seg(img)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def timing(photo512: Path, tmp: Path) -> dict:
    from autosweep_cad.pipeline.run import run_photo, segmenter

    img = load_photo(photo512)
    seg = segmenter(True)
    seg(img)
    times, stage1 = [], []
    for _ in range(10):
        t = time.perf_counter()
        s = seg(img)
        times.append(time.perf_counter() - t)
        stage1.append(s.seconds["segment"])
    peak = float(
        subprocess.run(
            [sys.executable, "-c", _PEAK.format(root=str(ROOT), photo=str(photo512))],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()[-1]
    )
    run_photo(photo512, tmp / "warm0")
    warm = []
    for i in range(3):
        t = time.perf_counter()
        run_photo(photo512, tmp / f"warm{i + 1}")
        warm.append(time.perf_counter() - t)
    cold = []
    for i in range(3):
        t = time.perf_counter()
        subprocess.run(
            [str(Path(sys.executable).with_name("autosweep")), "run", str(photo512), "-o", str(tmp / f"cold{i}"), "-q"],
            check=True,
        )
        cold.append(time.perf_counter() - t)
    return {
        "photo": f"{img.shape[1]}x{img.shape[0]}",
        "inference_s_median": round(statistics.median(times), 3),
        "stage1_s_median": round(statistics.median(stage1), 3),
        "peak_rss_mb": round(peak, 1),
        "warm_run_s_median": round(statistics.median(warm), 3),
        "cold_cli_s": round(statistics.median(cold), 3),
        "cold_cli_s_all": [round(c, 3) for c in cold],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=3000)
    ap.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "dev-real")
    ap.add_argument("--ablation", type=Path, default=ROOT / "runs")
    ap.add_argument("--skip-time", action="store_true")
    # The LeNet is cheap to run, and 200 scenes hold only about 300 bodies (a standard
    # error near 1.4 points at 94%): it is also measured on a larger set of its own.
    ap.add_argument("--trajectory-count", type=int, default=1000)
    ap.add_argument("--busy-count", type=int, default=100)
    args = ap.parse_args()
    out: dict = {"set": f"autosweep synth {args.count} --seed {args.seed} --size 256"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        generate(SynthConfig(count=args.count, seed=args.seed, size=256), tmp / "set", progress=False)
        scenes = sorted(p for p in (tmp / "set").glob("scene_*") if (p / "scene.json").is_file())
        # The ablation's rows keep every instance the network finds; the shipped row adds
        # the objectness test (recognition/vision/objectness.py).
        variants = {
            "stage 1 only": Segmenter(refine=False),
            "refined: prob + edge + contour": Segmenter(objectness=False),
            SHIPPED: Segmenter(),
        }
        for name, label in (
            ("refine_prob", "refined: prob only"),
            ("refine_edge", "refined: prob + edge"),
            ("refine_plain", "refined: all inputs, plain convs"),
        ):
            ckpt = args.ablation / name / "refine.pt"
            if ckpt.is_file():
                variants[label] = Segmenter(refine=ckpt, objectness=False)
        out["masks"] = {label: score_set(scenes, seg) for label, seg in variants.items()}
        out["trajectory"] = trajectory_accuracy(scenes)
        if args.trajectory_count:
            seed = args.seed + 500
            generate(SynthConfig(count=args.trajectory_count, seed=seed, size=256), tmp / "traj", progress=False)
            more = sorted(p for p in (tmp / "traj").glob("scene_*") if (p / "scene.json").is_file())
            out["trajectory_large"] = {
                "set": f"autosweep synth {args.trajectory_count} --seed {seed} --size 256",
                **trajectory_accuracy(more),
            }
        if args.busy_count:
            seed = args.seed + 700
            generate(SynthConfig(count=args.busy_count, seed=seed, size=256, busy=True), tmp / "busy", progress=False)
            busy = sorted(p for p in (tmp / "busy").glob("scene_*") if (p / "scene.json").is_file())
            out["busy"] = {
                "set": f"autosweep synth {args.busy_count} --seed {seed} --size 256 --busy",
                **score_set(busy, variants[SHIPPED]),
            }
        if args.real.is_dir():
            out["real"] = real_photos(args.real, RESULTS / "recognition-real")
        if not args.skip_time:
            generate(SynthConfig(count=1, seed=args.seed + 1, size=512, families=("mug",)), tmp / "big", progress=False)
            out["time"] = timing(tmp / "big" / "scene_000000" / "image.jpg", tmp)
    out["weights"] = {p.name: p.stat().st_size for p in sorted(WEIGHTS_DIR.glob("*.pt"))}
    (RESULTS / "recognition.json").write_text(json.dumps(out, indent=1) + "\n")

    classes = [c.value for c in MaskClass]
    print(f"\nmasks on {out['set']}:\n")
    print("| variant | mean IoU | " + " | ".join(f"IoU {c}" for c in classes) + " | AP@0.5 | AP@0.7 | AP@0.9 |")
    print("|---|" + "---:|" * (len(classes) + 4))
    for label, s in out["masks"].items():
        print(
            f"| {label} | {s['iou_mean']:.3f} | "
            + " | ".join(f"{s.get('iou_' + c, float('nan')):.3f}" for c in classes)
            + f" | {s['ap50_mean']:.3f} | {s['ap70_mean']:.3f} | {s['ap90_mean']:.3f} |"
        )
    if "busy" in out:
        b = out["busy"]
        print(
            f"\nshipped network on {b['set']}: mean IoU {b['iou_mean']:.3f}, AP@0.5 {b['ap50_mean']:.3f}, AP@0.7 {b['ap70_mean']:.3f}, AP@0.9 {b['ap90_mean']:.3f}"
        )
    t = out["trajectory"]
    print(
        f"\ntrajectory classifier: {t['accuracy']:.3f} on {t['bodies']} bodies (straight {t['straight_accuracy']:.3f}, curved {t['curved_accuracy']:.3f} of {t['curved_bodies']})"
    )
    if "trajectory_large" in out:
        t = out["trajectory_large"]
        print(
            f"trajectory classifier on {t['set']}: {t['accuracy']:.3f} on {t['bodies']} bodies (straight {t['straight_accuracy']:.3f}, curved {t['curved_accuracy']:.3f} of {t['curved_bodies']})"
        )
    for r in out.get("real", []):
        if r["status"] == "ok":
            print(
                f"| {r['photo']} | {r['size']} | {r['body_iou']:.3f} | {r['profile_iou']:.3f} | {r['model_iou']:.3f} | {r['parts']} |"
            )
        else:
            print(f"| {r['photo']} | {r['size']} | {r['status']}: {r['message']} |")
    if "time" in out:
        print("\n" + json.dumps(out["time"]))
    print(f"peak RSS of this benchmark: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
