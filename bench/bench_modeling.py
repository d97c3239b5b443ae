"""Benchmark: the modeling stage (masks -> part graph) against ground truth.

    python bench/bench_modeling.py [--count 90] [--seed 101] [--real ../shared/dev-real] [--no-real] [--out DIR]

Generates the fixed, seeded synthetic set `autosweep synth COUNT --seed SEED` (clutter
included, in a temporary folder, not committed) and scores it with the evaluation kit
(`autosweep_cad.pipeline.evaluate`, the code behind `autosweep eval`) twice, with the focal length
given and estimated; then the real photos (`--real`, evaluation only: silhouette IoU
against their masks); last, a whole warm `autosweep run --masks` on the sample mug, with
its stages. Writes bench/results/modeling.json and prints the Markdown tables quoted in
the README; the full reports land in bench/results/modeling-*/ (not committed). ``--out
DIR`` writes both there instead (a trial run that leaves the committed results alone);
``--no-real`` skips the real photos.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from autosweep_cad.pipeline.evaluate import EvalConfig, evaluate
from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results"


def warm_run(repeats: int = 5) -> dict:
    """A whole warm ``autosweep run PHOTO --masks DIR`` (every file written) on the
    sample mug, 512 px: median seconds and the mean of each stage."""
    import statistics
    import time

    from autosweep_cad.pipeline.run import run_with_masks

    samples = Path(__file__).resolve().parents[1] / "samples"
    with tempfile.TemporaryDirectory() as tmp:
        run_with_masks(samples / "mug.jpg", samples / "mug_masks", Path(tmp) / "warmup")
        total, stages = [], {}
        for i in range(repeats):
            t = time.perf_counter()
            res = run_with_masks(samples / "mug.jpg", samples / "mug_masks", Path(tmp) / f"run{i}")
            total.append(time.perf_counter() - t)
            for k, v in res.seconds.items():
                stages.setdefault(k, []).append(v)
    return {
        "photo": "samples/mug.jpg --masks samples/mug_masks (512 px)",
        "parts": len(res.graph.parts),
        "seconds_median": round(statistics.median(total), 3),
        "stage_seconds_mean": {k: round(statistics.mean(v), 3) for k, v in stages.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=90)
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "dev-real")
    ap.add_argument("--no-real", action="store_true", help="skip the real photos")
    ap.add_argument(
        "--out",
        type=Path,
        default=RESULTS,
        help="where modeling.json and the reports go (default bench/results; another folder for a trial run)",
    )
    args = ap.parse_args()
    results = args.out
    results.mkdir(parents=True, exist_ok=True)
    out: dict = {"set": f"autosweep synth {args.count} --seed {args.seed} --size 256"}
    with tempfile.TemporaryDirectory() as tmp:
        generate(SynthConfig(count=args.count, seed=args.seed, size=256), Path(tmp), progress=False)
        for mode, known in (("given", True), ("estimated", False)):
            rep = evaluate(Path(tmp), results / f"modeling-{mode}", EvalConfig(known_camera=known), progress=False)
            out[mode] = rep["summary"]
    if args.real.is_dir() and not args.no_real:
        rep = evaluate(args.real, results / "modeling-real", EvalConfig(), progress=False)
        out["real"] = [{k: r.get(k) for k in ("scene", "status", "iou", "seconds", "parts")} for r in rep["rows"]]
    out["warm_run"] = warm_run()
    (results / "modeling.json").write_text(json.dumps(out, indent=1) + "\n")
    for mode in ("given", "estimated"):
        print(f"\nfocal {mode}:\n")
        print(
            "| group | scenes | no part | silhouette IoU | 3D error median | 3D error mean | focal error median | valid | s/part |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for g, s in out[mode].items():
            pct = lambda k, s=s: f"{100 * s[k]:.2f}%" if k in s else "—"  # noqa: E731
            print(
                f"| {g} | {s['scenes']} | {s['no_part'] + s['errors']} | {s.get('iou_mean', float('nan')):.3f} | {pct('err3d_median')} | {pct('err3d_mean')} | {pct('focal_err_median')} | {pct('valid_rate')} | {s.get('seconds_per_part_median', float('nan')):.2f} |"
            )
    w = out["warm_run"]
    print(
        f"\nwarm run --masks, {w['photo']}, {w['parts']} parts: {w['seconds_median']:.2f} s; "
        + ", ".join(f"{k} {v:.2f}" for k, v in w["stage_seconds_mean"].items())
    )
    for r in out.get("real", []):
        print(
            f"| {r['scene']} | {r['iou']:.3f} | {r['seconds']:.2f} |"
            if r["status"] == "ok"
            else f"| {r['scene']} | {r['status']} | |"
        )


if __name__ == "__main__":
    main()
