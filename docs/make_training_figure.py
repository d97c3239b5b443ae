"""Draw docs/training.png from the training logs kept in docs/training/.

    python docs/make_training_figure.py

The logs are the ``log.jsonl`` files of the runs that made the shipped weights (copied
from ``runs/<name>/`` when the weights were published). GeoNet's runs (geonet, then
geonet_more and geonet_long, each from the last one's checkpoint) are drawn on one time
axis.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent
LOGS = HERE / "training"
#: GeoNet's runs in order (geonet_more.toml starts from geonet's checkpoint, and so on).
GEONET_CHAIN = ("geonet", "geonet_more", "geonet_long", "geonet_restart", "geonet_restart2", "geonet_busy")


def _rows(name: str) -> list[dict]:
    path = LOGS / f"{name}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def _evals(rows: list[dict], offset: float = 0.0) -> tuple[list[float], list[dict]]:
    ev = [r for r in rows if "eval" in r]
    return [offset + r["seconds"] / 60 for r in ev], [r["eval"] for r in ev]


def main() -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    # The chain of GeoNet runs, each continued from the last one's checkpoint.
    t, e, starts, offset = [], [], [], 0.0
    for name in GEONET_CHAIN:
        rows = _rows(name)
        if not rows:
            continue
        tt, ee = _evals(rows, offset)
        if t:
            starts.append(offset)
        t, e = t + tt, e + ee
        offset += rows[-1]["seconds"] / 60
    ax = axes[0]
    for key, label in (
        ("iou_mean", "mean mask IoU"),
        ("iou_cylinder_body", "cylinder body IoU"),
        ("iou_cuboid_body", "cuboid body IoU"),
        ("iou_cylinder_profile", "cylinder profile IoU"),
        ("ap70_mean", "AP@0.7"),
    ):
        ax.plot(t, [x.get(key) for x in e], "o-", ms=3, label=label)
    for x in starts:
        ax.axvline(x, color="gray", ls=":", lw=1)
    ax.set(title="GeoNet stage 1 (validation, seed 2000)", xlabel="training time on 1 CPU core (min)", ylim=(0, 1))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    for ax, names, keys, title in (
        (
            axes[1],
            ("refine", "refine_edge", "refine_prob", "refine_plain"),
            ("iou_refined",),
            "refinement: whole-instance IoU",
        ),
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
