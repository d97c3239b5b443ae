"""Benchmark: synthetic-scene throughput (render + all ground truth written).

    python bench/bench_synth.py [--count 400] [--workers 2]

Makes COUNT scenes at 256 px into a temporary folder with `recognition.synth.generate`
(the code behind `autosweep synth`), timing the steady state (a warm-up batch first pays
the worker start-up: spawn + importing OpenCascade), and extrapolates to the issue's
20,000 images. Writes bench/results/synth.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results" / "synth.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=400)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        warm = 2 * args.workers
        t0 = time.perf_counter()
        generate(SynthConfig(count=warm, seed=1, size=args.size, workers=args.workers), Path(tmp), progress=False)
        t1 = time.perf_counter()
        # Same folder, more scenes: the first `warm` are kept, the rest are new work.
        summaries = generate(
            SynthConfig(count=warm + args.count, seed=1, size=args.size, workers=args.workers),
            Path(tmp),
            progress=False,
        )
        t2 = time.perf_counter()
        files = sum(1 for _ in Path(tmp).rglob("*") if _.is_file())
        size_mb = sum(p.stat().st_size for p in Path(tmp).rglob("*") if p.is_file()) / 1e6
    steady = args.count / ((t2 - t1) - 0.0)
    result = {
        "count": args.count,
        "workers": args.workers,
        "size": args.size,
        "startup_s": round(t1 - t0, 2),
        "scenes_per_s": round(steady, 2),
        "minutes_for_20000": round(20000 / steady / 60, 1),
        "mb_per_scene": round(size_mb / len(summaries), 3),
        "files": files,
        "mean_scene_s_one_worker": round(sum(s["seconds"] for s in summaries[warm:]) / args.count, 3),
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
