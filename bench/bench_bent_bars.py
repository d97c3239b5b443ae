"""Benchmark: bent bars (curved boxes), which the modeling benchmark counts among its
cuboids (3 of its 90 scenes), on sets of their own, focal length given, true masks; and
with ``--families`` any other curved family (horns, bent pipes, spouts).

    python bench/bench_bent_bars.py [--sets 101:20,202:40,303:40,404:120] [--families bent_bar]
        [--out bench/results/bent_bars.json] [--true-plane]

Each set is ``autosweep synth COUNT --seed SEED --families FAMILY`` (clutter included,
in a temporary folder). Per scene: the 3D error of the evaluation kit
(:func:`autosweep_cad.pipeline.evaluate.chamfer_error`), how far the model's bend plane
is from the true one (degrees), and whether the body was swept from its seen end face or
from the side (no face seen, or the face refused). The table splits the two: one view
does not tell a bent body's plane from its silhouette alone, and the plane error is what
the 3D error follows. Where a bar's face is seen, its normal as the face's vanishing
points give it (:func:`~recognition.modeling.profile_fit.rectangle_from_quad`) and as the
body leaving it places it (:func:`recognition.modeling.body.bar_end_face`), each against
the bar's true end tangent. Other families write ``bench/results/curved_FAMILY.json``
unless ``--out`` says otherwise.

``--true-plane`` is a diagnostic, not the product: each body is modeled again with its
true bend plane as the only plane tried (``ModelingOptions.bend_plane``), which tells
what the plane costs.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
from pathlib import Path

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import PartGraph, load_graph
from autosweep_cad.graph.axis import axis_edge, sample_path
from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
from autosweep_cad.pipeline.run import trajectory_classifier
from recognition.masks import MaskSet, read_masks
from recognition.modeling import ModelingOptions, body, model_from_masks
from recognition.modeling.profile_fit import fit_quad, rectangle_from_quad
from recognition.synth.engine import SynthConfig, generate

RESULTS = Path(__file__).resolve().parent / "results"


def _plane_normal(graph: PartGraph) -> np.ndarray:
    """The first part's bend-plane normal in the camera frame."""
    assert graph.camera is not None
    return np.asarray(graph.camera.world_from_camera)[:3, :3].T @ np.asarray(graph.parts[0].trajectory.plane.normal)


def _degrees(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(u @ v)) / float(np.linalg.norm(u) * np.linalg.norm(v)))))


def face_normals(masks: MaskSet, truth: PartGraph) -> dict:
    """Degrees between the body's true end tangent and its seen face's normal: a bar's
    from the vanishing points and as placed by the body, a round face's from its
    ellipse (NaN where a fit gives none)."""
    assert truth.camera is not None
    k = Intrinsics.square(truth.camera.fx, masks.width, masks.height)
    tip = np.asarray(truth.camera.world_from_camera)[:3, :3].T @ sample_path(axis_edge(truth.parts[0])).tangents[-1]
    face = masks.profiles[0]
    union = np.logical_or.reduce([i.mask for i in masks.instances])
    out = {}
    if face.cls.is_cylinder:
        try:
            out["circle_deg"] = _degrees(body.tube_end_face(face, union, k).normal, tip)
        except BadInputError:
            out["circle_deg"] = math.nan
        return out
    # The previous release has no placed face (run against it, the bench gives NaN there).
    placed = getattr(body, "bar_end_face", None)
    fits = {"vanishing_deg": lambda q: rectangle_from_quad(q, k)}
    if placed is not None:
        fits["placed_deg"] = lambda q: placed(q, face.mask, union, k)
    for name, how in fits.items():
        try:
            out[name] = _degrees(how(fit_quad(face.mask, face.source)).normal, tip)
        except BadInputError:
            out[name] = math.nan
    return out


def score_scene(d: Path, classifier, true_plane: bool = False) -> dict:
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None  # a synthetic scene is rendered through its graph's camera
    masks = read_masks(d / "masks")
    res = model_from_masks(masks, focal_px=truth.camera.fx, classifier=classifier)
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    row = {
        "scene": d.name,
        "face_seen": bool(masks.profiles),
        "from_face": bool(masks.profiles) and not any("profile-less" in w for w in res.warnings),
        "err3d": chamfer_error(res.graph, pts, np.random.default_rng(0)),
        "plane_deg": _degrees(_plane_normal(res.graph), _plane_normal(truth)),
    }
    if masks.profiles:
        row.update(face_normals(masks, truth))
    if true_plane:
        n = _plane_normal(truth)
        options = ModelingOptions(bend_plane=(float(n[0]), float(n[1]), float(n[2])))
        res = model_from_masks(masks, focal_px=truth.camera.fx, classifier=classifier, options=options)
        row["err3d_true_plane"] = chamfer_error(res.graph, pts, np.random.default_rng(0))
    return row


def _summary(rows: list[dict]) -> dict:
    out: dict = {"scenes": len(rows)}
    for key in ("err3d", "plane_deg", "err3d_true_plane", "vanishing_deg", "placed_deg", "circle_deg"):
        vals = [r[key] for r in rows if key in r and not math.isnan(r[key])]
        if vals:
            out[f"{key}_median"] = statistics.median(vals)
    if rows:
        out["err3d_mean"] = statistics.mean(r["err3d"] for r in rows)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="101:20,202:40,303:40,404:120", help="SEED:COUNT pairs, comma-separated")
    ap.add_argument("--families", default="bent_bar", help="one curved family, e.g. horn")
    ap.add_argument("--out", type=Path, default=None, help="default bench/results/bent_bars.json for bent bars")
    ap.add_argument(
        "--true-plane", action="store_true", help="diagnostic: also model side-view bars in their true plane"
    )
    args = ap.parse_args()
    family = args.families
    out_path = args.out or RESULTS / ("bent_bars.json" if family == "bent_bar" else f"curved_{family}.json")
    classifier = trajectory_classifier()
    out = {}
    for item in args.sets.split(","):
        seed, count = (int(x) for x in item.split(":"))
        with tempfile.TemporaryDirectory() as tmp:
            generate(SynthConfig(count=count, seed=seed, size=256, families=(family,)), Path(tmp), progress=False)
            rows = [score_scene(d, classifier, args.true_plane) for d in sorted(Path(tmp).glob("scene_*"))]
        out[f"autosweep synth {count} --seed {seed} --families {family}"] = {
            "all": _summary(rows),
            "face_seen_rows": _summary([r for r in rows if r["face_seen"]]),
            "from_face": _summary([r for r in rows if r["from_face"]]),
            "from_side": _summary([r for r in rows if not r["from_face"]]),
            "faces_seen": sum(r["face_seen"] for r in rows),
            "rows": rows,
        }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(out, indent=1) + "\n")
    print(
        "| set | scenes | face seen | swept from it | 3D median | 3D mean | from the face | from the side"
        " | plane off | face normal off: vanishing points / placed (a bar's), or its ellipse (a round face's) |"
        + (" true plane: face / side |" if args.true_plane else "")
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if args.true_plane else ""))
    pct = lambda t, k="err3d_median": f"{100 * t[k]:.2f}%" if k in t else "—"  # noqa: E731
    deg = lambda t, k: f"{t[k]:.1f}°" if k in t else "—"  # noqa: E731
    for name, s in out.items():
        a, f, side, seen = s["all"], s["from_face"], s["from_side"], s["face_seen_rows"]
        print(
            f"| `{name}` | {a['scenes']} | {s['faces_seen']} | {f['scenes']} | {pct(a)} | {pct(a, 'err3d_mean')} | "
            f"{pct(f)} | {pct(side)} | {deg(a, 'plane_deg_median')} | "
            + (
                f"{deg(seen, 'circle_deg_median')} |"
                if "circle_deg_median" in seen
                else f"{deg(seen, 'vanishing_deg_median')} / {deg(seen, 'placed_deg_median')} |"
            )
            + (
                f" {pct(f, 'err3d_true_plane_median')} / {pct(side, 'err3d_true_plane_median')} |"
                if args.true_plane
                else ""
            )
        )


if __name__ == "__main__":
    main()
