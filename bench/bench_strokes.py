"""Benchmark: 3-Sweep strokes (recognition.modeling.strokes) against ground truth.

    python bench/bench_strokes.py [--count 20] [--seed 500] [--noise 3]

Generates ``count`` straight cans and ``count`` boxes (``recognition.synth``, 512 px, no
clutter, seeds ``seed ..``), derives from each true part graph the strokes a hand would
make (the true end circle's or end face's image through the true camera: the ellipse's
major axis and a point on its rim, or three corners of the face, and the axis from the
end's centre to the far end's), moves every stroke point by a seeded uniform
``±noise`` px, and models the masks the strokes give (``model_from_masks``, the true
focal length given, and the snapped far end of the axis as the body's end, as the studio
passes it: ``ends``). A part passes when its radius (box: width and height) and its
length are within 3 % of the truth, scale-free: each over the distance from the camera
to the visible end's centre. The modeling stage on the scene's true masks is scored the
same way beside it. Prints a Markdown table and writes bench/results/strokes.json.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from autosweep_cad.errors import AutosweepError
from autosweep_cad.graph import Camera, Circle, PartGraph, Rectangle, load_graph
from autosweep_cad.graph.camera import Intrinsics, world_to_camera
from recognition.masks import Instance, MaskClass, MaskSet, load_photo, read_masks
from recognition.metrics import mask_iou
from recognition.modeling import model_from_masks
from recognition.modeling.strokes import BoxStrokes, CylinderStrokes, masks_from_strokes
from recognition.synth.engine import SynthConfig, write_scene

RESULTS = Path(__file__).resolve().parent / "results"
#: A measure passes within this share of the truth.
TOLERANCE = 0.03
FAMILIES = {"can": "cylinder", "box": "cuboid"}


def _frame(part) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A straight part's visible (top) end centre, its far end's, and the section's
    in-plane normal and plane normal (world)."""
    p0, p1 = (np.asarray(p, dtype=float) for p in (part.trajectory.points[0], part.trajectory.points[-1]))
    top, bottom = (p1, p0) if p1[2] >= p0[2] else (p0, p1)
    t = (top - bottom) / np.linalg.norm(top - bottom)
    n = np.asarray(part.trajectory.plane.normal, dtype=float)
    e1 = np.cross(n, t)
    return top, bottom, e1 / np.linalg.norm(e1), n


def _camera(graph: PartGraph) -> Camera:
    if graph.camera is None:
        raise ValueError(f"{graph.name}: a generated scene's graph has its camera")
    return graph.camera


def _end_scales(part) -> tuple[float, float]:
    """The profile's scale at the end with the larger Z (the visible top), and at the other."""
    p0, p1 = part.trajectory.points[0], part.trajectory.points[-1]
    first, last = float(part.scales[0]), float(part.scales[-1])
    return (last, first) if p1[2] >= p0[2] else (first, last)


def _rim(image, centre: np.ndarray, radius: float, e1: np.ndarray, e2: np.ndarray):
    """The image of a circle (world): its ellipse's centre and its major and minor
    semi-axis vectors, px."""
    import cv2

    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rim = image(centre + radius * (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)))
    (cx, cy), (d1, d2), ang = cv2.fitEllipseDirect(rim.astype(np.float32))
    u = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
    if d2 > d1:
        d1, d2, u = d2, d1, np.array([-u[1], u[0]])
    v = np.array([-u[1], u[0]])
    return np.array([cx, cy]), u * d1 / 2, v * d2 / 2


def true_strokes(truth: PartGraph, rng: np.random.Generator, noise: float) -> CylinderStrokes | BoxStrokes:
    """The strokes a hand would make on the true part, each point moved by ±noise px."""
    part = truth.parts[0]
    camera = _camera(truth)
    k = Intrinsics.of(camera)
    m = camera.world_from_camera
    top, bottom, e1, e2 = _frame(part)
    s, s_far = _end_scales(part)

    def image(points: np.ndarray) -> np.ndarray:
        return k.project(world_to_camera(points, m))

    def jitter(px: np.ndarray) -> np.ndarray:
        return px + rng.uniform(-noise, noise, size=px.shape)

    if isinstance(part.profile, Circle):
        # As a hand sees them: the ends are ellipses, and the axis runs between their
        # centres (under perspective not quite the circles' centres' images).
        top_rim, bottom_rim = (
            _rim(image, c, part.profile.radius * sc, e1, e2) for c, sc in ((top, s), (bottom, s_far))
        )
        (c, major, minor), (c_far, _, _) = top_rim, bottom_rim
        across = np.array([c - major, c + major])
        return CylinderStrokes(jitter(across), jitter(c + minor), jitter(np.array([c, c_far])))
    axis = image(np.array([top, bottom]))  # a face's centre: where its diagonals cross, exactly
    assert isinstance(part.profile, Rectangle)
    w, h = part.profile.width * s / 2, part.profile.height * s / 2
    turn = math.radians(part.profile.angle_deg)  # the rectangle turned about the axis
    f1, f2 = math.cos(turn) * e1 + math.sin(turn) * e2, -math.sin(turn) * e1 + math.cos(turn) * e2
    corners = image(top + np.array([[-w, -h], [w, -h], [w, h]]) @ np.array([f1, f2]))
    return BoxStrokes(jitter(corners), jitter(axis))


def measures(graph: PartGraph) -> dict[str, float]:
    """Scale-free sizes of the first part: each over the distance from the camera to the
    visible end's centre (radius, or the sorted width and height; and the length)."""
    part = graph.parts[0]
    top, bottom, _, _ = _frame(part)
    depth = float(np.linalg.norm(world_to_camera(top[None], _camera(graph).world_from_camera)[0]))
    s = _end_scales(part)[0]
    out = {"length": float(np.linalg.norm(top - bottom)) / depth}
    if isinstance(part.profile, Circle):
        out["radius"] = part.profile.radius * s / depth
    else:
        assert isinstance(part.profile, Rectangle)
        small, large = sorted((part.profile.width * s, part.profile.height * s))
        out["side_small"], out["side_large"] = small / depth, large / depth
    return out


def _score(got: PartGraph, truth: PartGraph) -> dict:
    want = measures(truth)
    if got.parts[0].kind is not truth.parts[0].kind or got.parts[0].trajectory.curve.value != "line":
        return {"pass": False, "why": f"modeled as a {got.parts[0].kind.value} {got.parts[0].trajectory.curve.value}"}
    have = measures(got)
    errors = {key: abs(have[key] / want[key] - 1.0) for key in want}
    return {"pass": max(errors.values()) <= TOLERANCE, "errors": {k: round(v, 4) for k, v in errors.items()}}


def one_scene(family: str, seed: int, noise: float, tmp: Path) -> dict:
    """One generated scene scored from its strokes and from its true masks."""
    write_scene(SynthConfig(count=1, seed=seed, size=512, families=(family,), clutter=False), 0, tmp)
    scene = tmp / "scene_000000"
    truth = load_graph(scene / "parts.json")
    image = load_photo(scene / "image.jpg")
    rng = np.random.default_rng(seed)
    row: dict = {"family": family, "seed": seed}
    t0 = time.perf_counter()
    try:
        strokes = true_strokes(truth, rng, noise)
        got = masks_from_strokes(image, strokes)
        cls_body, cls_prof = (
            (MaskClass.CYLINDER_BODY, MaskClass.CYLINDER_PROFILE)
            if family == "can"
            else (MaskClass.CUBOID_BODY, MaskClass.CUBOID_PROFILE)
        )
        masks = MaskSet(
            image.shape[1],
            image.shape[0],
            (Instance(cls_body, 0, got.body, "strokes"), Instance(cls_prof, 0, got.profile, "strokes")),
        )
        # As the studio does: the stroked body's far end, snapped, gives its length.
        ends = {masks.bodies[0].name: got.far_end}
        row["strokes"] = _score(model_from_masks(masks, focal_px=_camera(truth).fx, ends=ends).graph, truth)
        true_masks = read_masks(scene / "masks")
        row["strokes"]["body_iou"] = round(mask_iou(got.body, true_masks.bodies[0].mask), 4)
        if true_masks.profiles:  # (a box seen edge-on to its top has no profile mask)
            row["strokes"]["profile_iou"] = round(mask_iou(got.profile, true_masks.profiles[0].mask), 4)
    except AutosweepError as err:
        row["strokes"] = {"pass": False, "why": str(err)}
    row["strokes"]["seconds"] = round(time.perf_counter() - t0, 2)
    true_masks = read_masks(scene / "masks")
    row["true_masks"] = _score(model_from_masks(true_masks, focal_px=_camera(truth).fx).graph, truth)
    return row


def _table(rows: list[dict], noise: float) -> tuple[str, dict]:
    summary: dict = {}
    lines = [
        f"| family | scenes | strokes ±{noise:g} px: within 3 % | true masks: within 3 % "
        "| strokes: median worst error | strokes' masks: median IoU body / profile |",
        "|---|---|---|---|---|---|",
    ]
    for family in FAMILIES:
        mine = [r for r in rows if r["family"] == family]
        if not mine:
            continue
        ok = sum(r["strokes"]["pass"] for r in mine)
        ok_true = sum(r["true_masks"]["pass"] for r in mine)
        worst = [max(r["strokes"]["errors"].values()) for r in mine if "errors" in r["strokes"]]
        med = float(np.median(worst)) if worst else math.nan
        body_iou = float(
            np.median([r["strokes"]["body_iou"] for r in mine if "body_iou" in r["strokes"]] or [math.nan])
        )
        profile_iou = float(
            np.median([r["strokes"]["profile_iou"] for r in mine if "profile_iou" in r["strokes"]] or [math.nan])
        )
        summary[family] = {
            "scenes": len(mine),
            "strokes_pass_share": ok / len(mine),
            "true_masks_pass_share": ok_true / len(mine),
            "strokes_median_worst_error": med,
            "strokes_refused": len(mine) - len(worst),
            "median_body_iou": body_iou,
            "median_profile_iou": profile_iou,
        }
        lines.append(
            f"| {family} | {len(mine)} | {ok}/{len(mine)} ({100 * ok / len(mine):.0f} %) | "
            f"{ok_true}/{len(mine)} ({100 * ok_true / len(mine):.0f} %) | {100 * med:.1f} % | "
            f"{body_iou:.3f} / {profile_iou:.3f} |"
        )
    return "\n".join(lines), summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=20, help="scenes per family (cans, boxes)")
    ap.add_argument("--seed", type=int, default=500)
    ap.add_argument("--noise", type=float, default=3.0, help="uniform noise on every stroke point, px")
    ap.add_argument("--families", default="can,box")
    args = ap.parse_args()
    rows = []
    t0 = time.perf_counter()
    for family in args.families.split(","):
        for i in range(args.count):
            with tempfile.TemporaryDirectory() as tmp:
                rows.append(one_scene(family, args.seed + i, args.noise, Path(tmp)))
            print(json.dumps(rows[-1]), flush=True)
    table, summary = _table(rows, args.noise)
    print()
    print(table)
    RESULTS.mkdir(exist_ok=True)
    doc = {
        "command": f"python bench/bench_strokes.py --count {args.count} --seed {args.seed} --noise {args.noise:g}",
        "tolerance": TOLERANCE,
        "seconds": round(time.perf_counter() - t0, 1),
        "summary": summary,
        "scenes": rows,
    }
    (RESULTS / "strokes.json").write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
