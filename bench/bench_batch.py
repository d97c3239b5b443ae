"""Throughput and memory of `autosweep batch` on synthetic photos with their masks.

    nice -n 15 python bench/bench_batch.py [--photos 20] [--load 200] [--size 128] [--seed 11] [--workers 1,2]

1. ``--photos`` scenes through a local cluster of each of ``--workers`` (1 and 2; with 8
   on this 2-core machine, 8 single-threaded workers share 2 cores as a larger machine's
   would have 8: its throughput per core is the figure that carries): photos per
   second over the whole batch (cluster start and each worker's warm-up included)
   and in the steady state (from the first photo done to the last), and what each
   worker's first photo cost against its later ones (the workers warm up when they
   start: ``autosweep_cad/pipeline/warm.py``).
2. ``--load`` scenes through 2 workers: every worker's peak resident memory after each
   photo (``rss_mb`` of the report), and its resident memory now, sampled each second:
   the peak rises when one photo needs more memory; the memory now shows whether it grows
   per photo (a leak).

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
    per_worker: dict[int, list[tuple[float, float, str]]] = {}
    for r, t in zip(records, done_at):
        per_worker.setdefault(r["worker"], []).append((t, r["seconds"], r["input"]))
    firsts, later, first_photos = [], [], []
    for runs in per_worker.values():
        runs.sort()
        firsts.append(runs[0][1])
        first_photos.append(runs[0][2])
        later += [s for _, s, _ in runs[1:]]
    first, rest = statistics.median(firsts), statistics.median(later) if later else float("nan")
    return {
        "first_photo_s": round(first, 3),
        "later_photo_s": round(rest, 3),
        "first_over_later": round(first / rest, 2),
        # Photos differ in cost: which came first, to weigh each against itself elsewhere.
        "first_photos": sorted(first_photos),
        "photo_s": {r["input"]: r["seconds"] for r in records},
    }


def _first_vs_itself(runs: list[dict]) -> None:
    """Each run's first photos against the same photos in the other runs of the batch,
    where they were not first. Photos differ several-fold in cost, so "first against
    later" also measures which photo came first; and runs differ in how many workers
    share a core. So each photo's time is taken relative to its run's median photo, and
    that relative cost as a first photo is divided by its relative cost elsewhere."""
    for t in runs:
        ratios = []
        for photo in t["first_photos"]:
            here = t["photo_s"].get(photo)
            elsewhere = [
                o["photo_s"][photo] / o["median_photo_s"]
                for o in runs
                if o is not t and photo not in o["first_photos"] and o["photo_s"].get(photo)
            ]
            if here and elsewhere:
                ratios.append(here / t["median_photo_s"] / statistics.median(elsewhere))
        t["first_over_itself_later"] = round(statistics.median(ratios), 2) if ratios else None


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


class _Sampler:
    """Every worker process's resident memory now (not its peak), sampled each ``every``
    seconds in a thread while the batch runs: the workers are this process's children
    (the local cluster's nannies run in this process; psutil comes with Dask)."""

    def __init__(self, every: float = 1.0) -> None:
        import threading

        self.every, self.series = every, {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> _Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        import psutil

        me = psutil.Process()
        while not self._stop.wait(self.every):
            for child in me.children(recursive=True):
                try:
                    mb = child.memory_info().rss / 2**20
                except psutil.Error:
                    continue
                if mb > 100:  # a worker, not the resource tracker
                    self.series.setdefault(child.pid, []).append(round(mb, 1))

    def summary(self) -> list[dict]:
        out = []
        for series in self.series.values():
            if len(series) < 10:
                continue
            tenth, half = series[len(series) // 10], series[len(series) // 2 :]
            out.append(
                {
                    "samples": len(series),
                    "rss_mb_at_10pct": tenth,
                    "rss_mb_at_end": series[-1],
                    "rss_mb_max": max(series),
                    "rss_mb_median_second_half": statistics.median(half),
                }
            )
        return out


def _memory(scenes: list[Path]) -> dict:
    with tempfile.TemporaryDirectory(dir=ROOT / "data") as tmp, _Sampler() as sampler:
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
        # The peak above also rises when one photo needs more; the memory now shows a leak.
        "resident_now": sampler.summary(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--photos", type=int, default=20)
    ap.add_argument("--load", type=int, default=200)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument(
        "--workers",
        default="1,2",
        help="worker counts for the throughput, comma-separated; the first is the speed-ups' base "
        "(e.g. 1,2,8: 8 single-threaded workers on a 2-core machine simulate a larger one)",
    )
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "batch.json")
    args = ap.parse_args()
    try:
        counts = [int(w) for w in args.workers.split(",")]
    except ValueError:
        ap.error(f"--workers must be whole numbers separated by commas (got {args.workers!r})")
    if not counts or min(counts) < 1:
        ap.error("--workers must name at least one count, each at least 1")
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
        "throughput": [_throughput(scenes[: args.photos], w) for w in counts],
    }
    _first_vs_itself(report["throughput"])
    base = report["throughput"][0]
    cores = os.cpu_count() or 1
    for t in report["throughput"]:
        # Throughput per core the workers can use: more workers than cores share them.
        t["photos_per_s_per_core"] = round(t["photos_per_s"] / min(t["workers"], cores), 3)
        t["speedup"] = round(t["photos_per_s"] / base["photos_per_s"], 2)
        if base["steady_photos_per_s"] and t["steady_photos_per_s"]:
            t["steady_speedup"] = round(t["steady_photos_per_s"] / base["steady_photos_per_s"], 2)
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
