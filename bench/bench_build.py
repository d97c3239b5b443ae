"""Benchmark: build + export time per part, and the CLI's cold start.

    python bench/bench_build.py            # prints a Markdown table, writes bench/results/build.json

Each graph holds four parts (straight cylinder, curved tapered cylinder, straight
cuboid, curved cuboid) with F frames each, F in 10, 50, 200. One round builds the
B-rep solids and writes every output (STEP, STL, 3MF, GLB, parts.json) in a warm
process; the figure is the median of the rounds divided by four. The cold start is
`autosweep --help` in a new process, median of several runs.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from autosweep_cad.files.export import write_outputs
from autosweep_cad.graph import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)
from autosweep_cad.solids.build import build_model

RESULTS = Path(__file__).resolve().parent / "results" / "build.json"
XZ = TrajectoryPlane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
CURVE = ((0.0, 0.0, 0.0), (0.0, 0.0, 60.0), (25.0, 0.0, 100.0), (70.0, 0.0, 115.0), (110.0, 0.0, 100.0))


def bench_graph(frames: int) -> PartGraph:
    taper = tuple(float(s) for s in np.linspace(1.0, 0.5, frames))
    wobble = tuple(float(s) for s in 1.0 + 0.15 * np.sin(np.linspace(0, np.pi, frames)))
    line = Trajectory(CurveKind.LINE, XZ, ((0.0, 0.0, 0.0), (0.0, 0.0, 90.0)))
    curve = Trajectory(CurveKind.SPLINE, XZ, CURVE)
    parts = (
        Part("straight_cylinder", PartKind.CYLINDER, Circle(20.0), line, wobble),
        Part("curved_cylinder", PartKind.CYLINDER, Circle(9.0), curve, taper),
        Part("straight_cuboid", PartKind.CUBOID, Rectangle(30.0, 18.0), line, wobble),
        Part("curved_cuboid", PartKind.CUBOID, Rectangle(12.0, 8.0, 15.0), curve, taper),
    )
    return PartGraph(parts=parts, name=f"bench_{frames}").validated()


def time_round(graph: PartGraph, out: Path) -> tuple[float, float]:
    t0 = time.perf_counter()
    model = build_model(graph)
    t1 = time.perf_counter()
    write_outputs(model, out)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1


def cold_help(runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "autosweep_cad", "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        time_round(bench_graph(10), Path(tmp) / "warmup")  # imports, first OCC calls
        for frames in (10, 50, 200):
            graph = bench_graph(frames)
            n = len(graph.parts)
            rounds = [time_round(graph, Path(tmp) / f"f{frames}_{i}") for i in range(args.rounds)]
            build = statistics.median(r[0] for r in rounds) / n
            export = statistics.median(r[1] for r in rounds) / n
            total = statistics.median(r[0] + r[1] for r in rounds) / n
            rows.append(
                {"frames": frames, "build_s_per_part": build, "export_s_per_part": export, "total_s_per_part": total}
            )
    help_s = cold_help(7)
    result = {
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "rounds": args.rounds,
        "rows": rows,
        "cold_help_s": help_s,
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print("| frames | build s/part | export s/part | total s/part |")
    print("|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['frames']} | {r['build_s_per_part']:.3f} | {r['export_s_per_part']:.3f} | {r['total_s_per_part']:.3f} |"
        )
    print(f"\n`autosweep --help` cold start: {help_s:.3f} s (median of 7)")


if __name__ == "__main__":
    main()
