"""Throughput and memory of `autosweep batch` on synthetic photos with their masks.

    nice -n 15 python bench/bench_batch.py [--photos 20] [--load 200] [--size 128] [--seed 11]

1. ``--photos`` scenes through a local cluster of 1 and then 2 workers: photos per
   second over the whole batch (cluster start and each worker's warm-up included)
   and in the steady state (from the first photo done to the last), and what each
   worker's first photo cost against its later ones (the workers warm up when they
   start: ``autosweep_cad/pipeline/warm.py``).
2. ``--load`` scenes through 2 workers: every worker's peak resident memory after each
   photo, to show it stays flat (no growth per photo).

The scenes come from `autosweep synth` (seeded, kept in data/, which git ignores). The
focal length is given (--fov 40 for every photo), as in the modeling benchmark's "given"
runs. Writes bench/results/batch.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from autosweep_cad.pipeline.batch import RunOptions, run_batch

OPTIONS = RunOptions(fov_deg=40.0)


def _scenes(n: int, size: int, seed: int) -> list[Path]:
    from autosweep_cad.cli import main

    root = ROOT / "data" / f"bench-batch-{size}px-seed{seed}"
    assert (
        main(["synth", str(n), "-o", str(root), "--seed", str(seed), "--size", str(size), "--workers", "2", "-q"]) == 0
    )
    return sorted(root.glob("scene_*"))[:n]


def _first_vs_later(records: list[dict], done_at: list[float]) -> dict:
    """Each worker's first photo (in the order its photos finished) against the median of
    its later ones, in seconds of the photo itself."""
    per_worker: dict[int, list[tuple[float, float]]] = {}
    for r, t in zip(records, done_at):
        per_worker.setdefault(r["worker"], []).append((t, r["seconds"]))
    firsts, later = [], []
    for runs in per_worker.values():
        runs.sort()
        firsts.append(runs[0][1])
        later += [s for _, s in runs[1:]]
    first, rest = statistics.median(firsts), statistics.median(later) if later else float("nan")
    return {
        "first_photo_s": round(first, 3),
        "later_photo_s": round(rest, 3),
        "first_over_later": round(first / rest, 2),
    }


def _throughput(scenes: list[Path], workers: int) -> dict:
    with tempfile.TemporaryDirectory(dir=ROOT / "data") as tmp:
        t0 = time.perf_counter()
        result = run_batch(scenes, Path(tmp) / "out", workers=workers, options=OPTIONS, progress=False)
        wall = time.perf_counter() - t0
        ok_records = [r for r in result.records if r["out"]]
        done = [os.stat(Path(tmp) / "out" / r["out"] / ".autosweep-done.json").st_mtime for r in ok_records]
    ok = sum(r["status"] == "ok" for r in result.records)
    span = max(done) - min(done) if len(done) > 1 else float("nan")
    return {
        "workers": workers,
        "photos": len(scenes),
        "ok": ok,
        "wall_s": round(wall, 2),
        "photos_per_s": round(len(scenes) / wall, 3),
        "steady_photos_per_s": round((len(done) - 1) / span, 3) if span == span and span > 0 else None,
        "median_photo_s": round(statistics.median(r["seconds"] for r in result.records if r["seconds"]), 3),
        **_first_vs_later(ok_records, done),
    }


def _memory(scenes: list[Path]) -> dict:
    with tempfile.TemporaryDirectory(dir=ROOT / "data") as tmp:
        t0 = time.perf_counter()
        result = run_batch(scenes, Path(tmp) / "out", workers=2, options=OPTIONS, progress=False)
        wall = time.perf_counter() - t0
    # A worker's peak RSS never falls, so each worker's sorted values are in the order
    # it ran its photos (the report itself is in input order).
    per_worker: dict[int, list[float]] = {}
    for r in result.records:
        if r.get("worker"):
            per_worker.setdefault(r["worker"], []).append(r["rss_mb"])
    workers = []
    for series in per_worker.values():
        series.sort()
        tenth = max(1, len(series) // 10)
        workers.append(
            {
                "photos": len(series),
                "peak_rss_mb_after_first_10pct": series[tenth - 1],
                "peak_rss_mb_at_end": series[-1],
                "growth_mb": round(series[-1] - series[tenth - 1], 1),
                "growth_mb_per_100_photos": round(
                    100 * (series[-1] - series[tenth - 1]) / max(1, len(series) - tenth), 1
                ),
            }
        )
    return {
        "photos": len(scenes),
        "ok": sum(r["status"] == "ok" for r in result.records),
        "wall_s": round(wall, 1),
        "photos_per_s": round(len(scenes) / wall, 3),
        "workers": workers,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--photos", type=int, default=20)
    ap.add_argument("--load", type=int, default=200)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "batch.json")
    args = ap.parse_args()
    (ROOT / "data").mkdir(exist_ok=True)
    scenes = _scenes(max(args.photos, args.load), args.size, args.seed)
    report = {
        "command": "python bench/bench_batch.py " + " ".join(sys.argv[1:]),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "nice": os.nice(0),
            "load_avg_at_start": [round(x, 2) for x in os.getloadavg()],
        },
        "size_px": args.size,
        "seed": args.seed,
        "options": {"fov_deg": OPTIONS.fov_deg},
        "throughput": [_throughput(scenes[: args.photos], w) for w in (1, 2)],
    }
    t1, t2 = report["throughput"]
    report["speedup_2_vs_1"] = round(t2["photos_per_s"] / t1["photos_per_s"], 2)
    if t1["steady_photos_per_s"] and t2["steady_photos_per_s"]:
        report["steady_speedup_2_vs_1"] = round(t2["steady_photos_per_s"] / t1["steady_photos_per_s"], 2)
    if args.load:
        report["load"] = _memory(scenes[: args.load])
    report["machine"]["load_avg_at_end"] = [round(x, 2) for x in os.getloadavg()]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=1) + "\n")
    tmp.replace(args.out)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
