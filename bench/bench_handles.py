"""Benchmark: a mug's handle against its known truth (paper §5.4, last paragraph).

    python bench/bench_handles.py [--seeds 40:80] [--facing] [--out bench/results/handles.json]

Generates one clutter-free mug per seed (``recognition.synth``, 256 px, the same scenes
as the tests' ``_scene(tmp, "mug", seed)``), models it from its true masks with the focal
length given, and reports per scene: where the handle truly points as seen from the
camera (``view_deg``: 0 towards the camera, 90 to the side, 180 behind the body), how
far the modeled handle's plane is from the true one (``plane_deg``), whether it is
attached (its nearer end within the first of :data:`ATTACHED` body radii of the body's
axis) and closed (its other end within the second too: a handle that shows only its top
arm over the far rim ends where it passes out of sight), the 3D
error (Chamfer over the diagonal, as ``autosweep eval``) and the silhouette IoU. Scenes
whose handle mask is missing (hidden by the body) are listed as such, and handles of
which only a sliver shows (under :data:`SLIVER_PX` pixels) are summed up apart.

``--facing`` measures the previous rule: a handle not seen in front of its body stays in
the plane that faces the camera. The constants of the new rule were chosen on seeds 0-39;
report on others (the default, 40-79).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
from pathlib import Path

import numpy as np

from autosweep_cad.graph import PartGraph, load_graph
from autosweep_cad.graph.camera import world_to_camera
from autosweep_cad.pipeline.evaluate import SAMPLES, chamfer_error, surface_samples
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import read_masks
from recognition.metrics import mask_iou
from recognition.modeling import model_from_masks
from recognition.synth.engine import SynthConfig, write_scene

RESULTS = Path(__file__).resolve().parent / "results"
#: A handle is attached when its nearer end is within this many body radii of the body's
#: axis, closed when its farther end is within the second (a drawn handle's ends sit at
#: 0.85 radii).
ATTACHED = (1.1, 1.25)
#: A handle mask under this many pixels (of a 256 px image) is a sliver seen past the
#: body's outline: its plane is not told by so little.
SLIVER_PX = 100


def camera_normal(graph: PartGraph, part) -> np.ndarray:
    """A part's trajectory-plane normal (3,) in the camera frame."""
    assert graph.camera is not None
    return np.asarray(graph.camera.world_from_camera)[:3, :3].T @ np.asarray(part.trajectory.plane.normal)


def plane_angle(truth: PartGraph, graph: PartGraph) -> float:
    """Degrees between the true handle's plane and the modeled one's (0..90)."""
    (t,) = [p for p in truth.parts if p.parent is not None]
    (h,) = [p for p in graph.parts if p.name.startswith("handle_")]
    cos = abs(float(camera_normal(truth, t) @ camera_normal(graph, h)))
    return math.degrees(math.acos(min(1.0, cos)))


def view_angle(truth: PartGraph) -> float:
    """Degrees between the direction the true handle leaves its body and the direction
    from the body's axis to the camera, both square to the axis (0: the handle faces the
    camera; 180: it is behind the body)."""
    assert truth.camera is not None
    body = next(p for p in truth.parts if p.parent is None)
    handle = next(p for p in truth.parts if p.parent is not None)
    m = truth.camera.world_from_camera
    b = world_to_camera(np.array(body.trajectory.points)[[0, -1]], m)
    hp = world_to_camera(np.array(handle.trajectory.points), m)
    a = (b[1] - b[0]) / np.linalg.norm(b[1] - b[0])

    def square(v: np.ndarray) -> np.ndarray:
        v = v - (v @ a) * a
        return v / np.linalg.norm(v)

    out = square(hp[len(hp) // 2] - b[0])
    to_cam = square(-b[0])
    return math.degrees(math.acos(float(np.clip(out @ to_cam, -1.0, 1.0))))


def attachment_gaps(graph: PartGraph) -> list[float]:
    """Both handle ends' distances from the body's axis, in body radii, nearer first."""
    (h,) = [p for p in graph.parts if p.name.startswith("handle_")]
    body = graph.part(h.parent)
    ends = np.array(h.trajectory.points)[[0, -1]]
    b0, b1 = np.array(body.trajectory.points)[[0, -1]]
    a = (b1 - b0) / np.linalg.norm(b1 - b0)
    r = body.profile.radius * max(body.scales)
    return sorted(float(np.linalg.norm((e - b0) - ((e - b0) @ a) * a)) / r for e in ends)


def _keep_facing() -> None:
    """The previous rule in place of the current one: a handle not seen in front of its
    body keeps the camera-facing plane."""
    from recognition.modeling import attachments

    current = attachments.handle_plane

    def facing(body, parent, path2, k):
        return current(body, parent, path2, k) if attachments._in_front(body, parent) else parent.ref

    attachments.handle_plane = facing


def score(seed: int, root: Path) -> dict:
    """One generated mug's handle, scored."""
    out = root / str(seed)
    out.mkdir()
    write_scene(SynthConfig(count=1, seed=seed, size=256, families=("mug",), clutter=False), 0, out)
    d = out / "scene_000000"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    row: dict = {"seed": seed, "view_deg": round(view_angle(truth), 1)}
    meta = json.loads((d / "scene.json").read_text())
    if not any(e["file"] and e["part"] == "handle_0" for e in meta["instances"]):
        return {**row, "handle": "hidden"}
    masks = read_masks(d / "masks")
    row["handle_px"] = int(next(i.area for i in masks.bodies if i.area < max(b.area for b in masks.bodies)))
    graph = model_from_masks(masks, focal_px=truth.camera.fx).graph
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], SAMPLES, np.random.default_rng(0))
    union = masks.union()
    row.update(
        err3d=round(chamfer_error(graph, pts, np.random.default_rng(0)), 5),
        iou=round(mask_iou(model_silhouette(graph), union), 4),
    )
    if not any(p.name.startswith("handle_") for p in graph.parts):
        return {**row, "handle": "not modeled"}
    gaps = attachment_gaps(graph)
    return {
        **row,
        "handle": "modeled",
        "plane_deg": round(plane_angle(truth, graph), 1),
        "gaps": [round(g, 3) for g in gaps],
        "attached": bool(gaps[0] <= ATTACHED[0]),
        "closed": bool(gaps[0] <= ATTACHED[0] and gaps[1] <= ATTACHED[1]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="40:80", help="first:last (last excluded)")
    ap.add_argument("--facing", action="store_true", help="the previous rule, for a before/after")
    ap.add_argument("--out", type=Path, default=RESULTS / "handles.json")
    args = ap.parse_args()
    lo, hi = (int(v) for v in args.seeds.split(":"))
    if args.facing:
        _keep_facing()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [score(s, Path(tmp)) for s in range(lo, hi)]
    modeled = [r for r in rows if r["handle"] == "modeled"]
    summary: dict = {"scenes": len(rows), "handles_modeled": len(modeled)}
    seen = lambda r: r["handle_px"] >= SLIVER_PX  # noqa: E731
    for name, keep in (
        ("front (view < 60)", lambda r: seen(r) and r["view_deg"] < 60),
        ("side (60-120)", lambda r: seen(r) and 60 <= r["view_deg"] <= 120),
        ("behind (view > 120)", lambda r: seen(r) and r["view_deg"] > 120),
        (f"slivers (< {SLIVER_PX} px)", lambda r: not seen(r)),
        ("all", lambda r: True),
    ):
        sel = [r for r in modeled if keep(r)]
        if sel:
            summary[name] = {
                "scenes": len(sel),
                "plane_deg_median": round(statistics.median(r["plane_deg"] for r in sel), 1),
                "plane_deg_max": max(r["plane_deg"] for r in sel),
                "over_30deg": sum(r["plane_deg"] > 30 for r in sel),
                "attached": sum(r["attached"] for r in sel),
                "closed": sum(r["closed"] for r in sel),
                "err3d_median": round(statistics.median(r["err3d"] for r in sel), 5),
                "iou_mean": round(statistics.mean(r["iou"] for r in sel), 4),
            }
    rule = "previous (facing plane unless in front)" if args.facing else "current"
    report = {
        "set": f"mug seeds {lo}:{hi}, 256 px, no clutter, focal given",
        "rule": rule,
        "summary": summary,
        "rows": rows,
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print("| seed | view° | handle px | plane° | attached | closed | 3D error | IoU |")
    print("|---:|---:|---:|---:|---|---|---:|---:|")
    for r in rows:
        if r["handle"] != "modeled":
            print(f"| {r['seed']} | {r['view_deg']} | | {r['handle']} | | | {100 * r.get('err3d', math.nan):.2f}% | |")
            continue
        print(
            f"| {r['seed']} | {r['view_deg']} | {r['handle_px']} | {r['plane_deg']} | {r['attached']} | {r['closed']} | {100 * r['err3d']:.2f}% | {r['iou']:.3f} |"
        )
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
