"""Draw docs/training.png from the training logs kept in docs/training/.

    python docs/make_training_figure.py

The logs are the ``log.jsonl`` files of the runs that made the shipped weights (copied
from ``runs/<name>/`` when the weights were published). GeoNet's two runs (geonet, then
geonet_more from its last checkpoint) are drawn on one time axis.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent
LOGS = HERE / "training"


def _rows(name: str) -> list[dict]:
    path = LOGS / f"{name}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def _evals(rows: list[dict], offset: float = 0.0) -> tuple[list[float], list[dict]]:
    ev = [r for r in rows if "eval" in r]
    return [offset + r["seconds"] / 60 for r in ev], [r["eval"] for r in ev]


def main() -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    first, more = _rows("geonet"), _rows("geonet_more")
    t1, e1 = _evals(first)
    t2, e2 = _evals(more, offset=(first[-1]["seconds"] / 60 if first else 0.0))
    t, e = t1 + t2, e1 + e2
    ax = axes[0]
    for key, label in (("iou_mean", "mean mask IoU"), ("iou_cylinder_body", "cylinder body IoU"), ("iou_cuboid_body", "cuboid body IoU"), ("iou_cylinder_profile", "cylinder profile IoU"), ("ap70_mean", "AP@0.7")):
        ax.plot(t, [x.get(key) for x in e], "o-", ms=3, label=label)
    if t2:
        ax.axvline(t2[0] - 0.5, color="gray", ls=":", lw=1)
    ax.set(title="GeoNet stage 1 (validation, seed 2000)", xlabel="training time on 1 CPU core (min)", ylim=(0, 1))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    for ax, names, keys, title in (
        (axes[1], ("refine", "refine_edge", "refine_prob", "refine_plain"), ("iou_refined",), "refinement: whole-instance IoU"),
        (axes[2], ("trajectory",), ("accuracy", "curved_recall"), "trajectory LeNet"),
    ):
        for name in names:
            tt, ee = _evals(_rows(name))
            for key in keys:
                if ee:
                    ax.plot(tt, [x[key] for x in ee], "o-", ms=3, label=f"{name} {key}")
        if names[0] == "refine":
            coarse = [x["iou_coarse"] for x in _evals(_rows("refine"))[1]]
            if coarse:
                ax.axhline(coarse[0], color="gray", ls="--", lw=1, label="coarse input")
        ax.set(title=title, xlabel="training time (min)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(HERE / "training.png", dpi=100)


if __name__ == "__main__":
    main()
