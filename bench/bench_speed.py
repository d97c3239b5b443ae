"""Speed of `autosweep run` as ratios to references timed in the same run.

    python bench/bench_speed.py [--rounds 5] [--cold 3]   # a Markdown table; writes bench/results/speed.json

Absolute seconds differ several-fold between the machines this project runs on (and with
their load), so every figure is also given as a ratio to a reference measured beside it:

* **warm**, in this one process, rounds interleaved, median of ``--rounds``: a
  ResNet-50 forward pass at 512x512 (the bottleneck network of He et al. 2016, written
  here from torch alone, random weights, eval mode, no grad, torch's default threads:
  the reference), then :func:`run_photo` and :func:`run_with_masks` on
  ``samples/mug.jpg`` (with ``samples/mug_masks/``), each with its stages as the run
  records them (segment: reading, GeoNet and refinement; fit: the modeling stage up to
  its part graph; build: the B-rep solids and the confidence; write: every file);
* **cold**, new processes, interleaved, median of ``--cold``: a bare
  ``python -c "import torch, build123d"`` (the reference), ``autosweep run
  samples/mug.jpg`` and the same with ``--masks samples/mug_masks``, each from process
  start to its files written.

The targets (issue 19) are ratios: warm run <= 1.0x the forward pass, warm --masks <= 0.6x,
cold run <= 1.0x the bare imports, cold --masks <= 0.9x.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PHOTO = ROOT / "samples" / "mug.jpg"
MASKS = ROOT / "samples" / "mug_masks"
RESULTS = ROOT / "bench" / "results" / "speed.json"
#: Target ratios (issue 19): warm to the forward pass, cold to the bare imports.
TARGETS = {"run_photo": 1.0, "run_masks": 0.6, "cold_run": 1.0, "cold_masks": 0.9}
#: A run's recorded stage seconds -> the stage they belong to.
STAGES = {
    "read": "segment",
    "segment": "segment",
    "refine": "segment",
    "objectness": "segment",
    "masks": "segment",
    "build": "build",
}


def resnet50():
    """ResNet-50 (bottleneck blocks 3-4-6-3, widths 64-512, expansion 4), random weights,
    in eval mode: the reference network."""
    import torch
    from torch import nn

    def bn_conv(cin: int, cout: int, k: int, stride: int = 1) -> list:
        return [nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm2d(cout)]

    class Bottleneck(nn.Module):
        def __init__(self, cin: int, width: int, stride: int):
            super().__init__()
            relu = nn.ReLU(inplace=True)
            self.body = nn.Sequential(
                *bn_conv(cin, width, 1), relu, *bn_conv(width, width, 3, stride), relu, *bn_conv(width, 4 * width, 1)
            )
            self.skip = nn.Sequential(*bn_conv(cin, 4 * width, 1, stride)) if stride > 1 or cin != 4 * width else None

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.relu(self.body(x) + (x if self.skip is None else self.skip(x)))

    layers: list = [*bn_conv(3, 64, 7, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1)]
    cin = 64
    for i, (width, blocks) in enumerate(zip((64, 128, 256, 512), (3, 4, 6, 3))):
        for b in range(blocks):
            layers.append(Bottleneck(cin, width, 2 if b == 0 and i > 0 else 1))
            cin = 4 * width
    layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(cin, 1000)]
    torch.manual_seed(0)
    return nn.Sequential(*layers).eval()


def reference():
    """A function that runs the reference, one ResNet-50 pass on a 512x512 input, and
    returns its seconds (bench_studio.py times the same one)."""
    import torch

    net, x = resnet50(), torch.rand(1, 3, 512, 512)

    def forward() -> float:
        t0 = time.perf_counter()
        with torch.no_grad():
            net(x)
        return time.perf_counter() - t0

    return forward


def _stages(seconds: dict) -> dict[str, float]:
    out = {"segment": 0.0, "fit": 0.0, "build": 0.0, "write": 0.0}
    for k, v in seconds.items():
        out["fit" if k.startswith("model.") else STAGES.get(k, k)] += v
    return out


def _median_stages(runs: list[dict]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def warm(rounds: int, tmp: Path) -> dict:
    import torch

    from autosweep_cad.pipeline.run import run_photo, run_with_masks

    forward = reference()

    def run(fn, *args) -> dict[str, float]:
        out = tmp / "warm"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        seconds = fn(*args, out).seconds
        return {"total": time.perf_counter() - t0, **_stages(seconds)}

    forward(), run(run_photo, PHOTO), run(run_with_masks, PHOTO, MASKS)  # load, import, warm up
    ref, photo, masks = [], [], []
    for _ in range(rounds):
        ref.append(forward())
        photo.append(run(run_photo, PHOTO))
        masks.append(run(run_with_masks, PHOTO, MASKS))
    return {
        "threads": torch.get_num_threads(),
        "reference_s": statistics.median(ref),
        "run_photo": _median_stages(photo),
        "run_masks": _median_stages(masks),
    }


def cold(runs: int, tmp: Path) -> dict:
    cli = [sys.executable, "-m", "autosweep_cad", "run", str(PHOTO), "-q", "-o"]
    commands = {
        "bare_imports": lambda i: [sys.executable, "-c", "import torch, build123d"],
        "cold_run": lambda i: [*cli, str(tmp / f"cold{i}")],
        "cold_masks": lambda i: [*cli, str(tmp / f"masks{i}"), "--masks", str(MASKS)],
    }
    times: dict[str, list[float]] = {k: [] for k in commands}
    subprocess.run(commands["bare_imports"](0), check=True)  # the files in the page cache
    for i in range(runs):
        for name, command in commands.items():
            t0 = time.perf_counter()
            subprocess.run(command(i), check=True, cwd=ROOT)
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _row(what: str, s: float, ref: float, target: float | None = None) -> str:
    aim = f"≤ {target:.1f}×" if target is not None else ""
    met = "" if target is None else (" met" if s / ref <= target else " **not met**")
    return f"| {what} | {s:.3f} | {s / ref:.2f}× | {aim}{met} |"


def table(report: dict) -> str:
    w, c = report["warm"], report["cold"]
    ref, bare = w["reference_s"], c["bare_imports"]
    rows = ["| measured | seconds | ratio | target |", "|---|---:|---:|---|"]
    rows.append(_row("ResNet-50 forward, 512², warm (the warm reference)", ref, ref))
    for key, title in (("run_photo", "warm `run_photo`, samples/mug.jpg"), ("run_masks", "warm `run --masks`")):
        rows.append(_row(title, w[key]["total"], ref, TARGETS[key]))
        rows += [_row(f"  {stage}", w[key][stage], ref) for stage in ("segment", "fit", "build", "write")]
    rows.append(_row('`python -c "import torch, build123d"` (the cold reference)', bare, bare))
    rows.append(_row("cold `autosweep run samples/mug.jpg`", c["cold_run"], bare, TARGETS["cold_run"]))
    rows.append(_row("cold `autosweep run ... --masks`", c["cold_masks"], bare, TARGETS["cold_masks"]))
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5, help="warm rounds (median)")
    ap.add_argument("--cold", type=int, default=3, help="cold runs of each command (median)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        report = {"cold": cold(args.cold, Path(tmp)), "warm": warm(args.rounds, Path(tmp))}
    report = {
        "command": "python bench/bench_speed.py " + " ".join(sys.argv[1:]),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_avg_at_start": [round(v, 2) for v in load0],
            "load_avg_at_end": [round(v, 2) for v in os.getloadavg()],
        },
        "rounds": args.rounds,
        "cold_runs": args.cold,
        **report,
        "ratios": {
            "run_photo": report["warm"]["run_photo"]["total"] / report["warm"]["reference_s"],
            "run_masks": report["warm"]["run_masks"]["total"] / report["warm"]["reference_s"],
            "cold_run": report["cold"]["cold_run"] / report["cold"]["bare_imports"],
            "cold_masks": report["cold"]["cold_masks"] / report["cold"]["bare_imports"],
        },
        "targets": TARGETS,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(table(report))
    print(
        f"\nload average {report['machine']['load_avg_at_start']} at start, {report['machine']['load_avg_at_end']} at end"
    )


if __name__ == "__main__":
    main()
