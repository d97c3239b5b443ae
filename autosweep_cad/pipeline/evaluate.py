"""The evaluation kit: score the pipeline on a synthetic set or on real photos with masks.

``autosweep eval SET_DIR -o REPORT_DIR [--known-camera]`` runs the modeling stage on
every scene and reports, overall and per evaluation group:

* silhouette IoU of the model, projected through its own camera, vs the union of the masks;
* 3D error: the symmetric mean Chamfer-L1 distance between the model's and the true
  surfaces in the camera frame, after the one best scale about the camera centre (the
  only ambiguity of a single view), over the true bounding-box diagonal;
* focal-length error (estimated runs);
* valid/watertight output rate: the part graph builds to valid B-rep solids and every
  part's mesh is closed;
* seconds per stage.

A synthetic set is a folder made by ``autosweep synth`` (it has ``index.json``). A real
set is a folder of folders, each with ``image.*`` and ``masks/`` (like
``../shared/dev-real``); those get the silhouette metrics only, as they have no 3D truth.
Mask metrics (IoU per class, instance AP at 0.5/0.7/0.9) need predicted masks, which come
with the segmentation network.

Writes ``report.md``, ``report.json`` (every raw number), ``errors.png`` (histograms)
and ``worst.png`` (the worst scenes with their overlays).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autosweep_cad.errors import AutosweepError, BadInputError, NothingFoundError
from autosweep_cad.graph import PartGraph, load_graph
from autosweep_cad.graph.camera import world_to_camera
from autosweep_cad.pipeline.preview import graph_mesh, model_silhouette, overlay
from recognition.masks import MaskClass, load_photo, read_masks
from recognition.metrics import MaskScores, mask_iou
from recognition.modeling import ModelingOptions, model_from_masks

__all__ = ["EvalConfig", "chamfer_error", "evaluate", "surface_samples"]

SAMPLES = 4000
WORST_SHOWN = 6


@dataclass(frozen=True)
class EvalConfig:
    known_camera: bool = False
    masks: str = "given"
    limit: int | None = None

    #: With predicted masks: run GeoNet's stage 2 (boundary refinement).
    refine: bool = True

    def check(self) -> EvalConfig:
        if self.limit is not None and self.limit <= 0:
            raise BadInputError("--limit", f"must be > 0 (got {self.limit})")
        if self.masks not in ("given", "predicted"):
            raise BadInputError("--masks", f"must be given or predicted (got {self.masks})")
        return self


def surface_samples(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Area-weighted random points (n, 3) on a triangle mesh."""
    t = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    tt = t[pick]
    return tt[:, 0] + u[:, None] * (tt[:, 1] - tt[:, 0]) + v[:, None] * (tt[:, 2] - tt[:, 0])


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    return 0.5 * float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def chamfer_error(model: PartGraph, true_pts: np.ndarray, rng: np.random.Generator) -> float:
    """3D error of a model against true surface points (camera frame): Chamfer-L1 after
    the best scale about the camera centre (golden-section search), over the diagonal."""
    assert model.camera is not None  # a recognized model always has its photo's camera
    mesh = graph_mesh(model)
    cam_v = world_to_camera(mesh.vertices, model.camera.world_from_camera)
    pts = surface_samples(cam_v, mesh.faces, SAMPLES, rng)
    s0 = float(np.median(true_pts[:, 2]) / np.median(pts[:, 2]))
    lo, hi = 0.6 * s0, 1.6 * s0
    g = (math.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = _chamfer(a * pts, true_pts), _chamfer(b * pts, true_pts)
    for _ in range(18):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = _chamfer(a * pts, true_pts)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = _chamfer(b * pts, true_pts)
    diag = float(np.linalg.norm(true_pts.max(axis=0) - true_pts.min(axis=0)))
    return min(fa, fb) / diag


def _valid_and_watertight(graph: PartGraph) -> bool:
    from autosweep_cad.graph.tube import mesh_part
    from autosweep_cad.solids.build import build_model

    try:
        model = build_model(graph)
    except AutosweepError:
        return False
    return all(bp.solid.is_valid for bp in model.parts) and all(mesh_part(p).open_edges() == 0 for p in graph.parts)


def _score(
    name: str,
    photo: np.ndarray,
    masks_dir: Path,
    focal: float | None,
    truth_pts: np.ndarray | None,
    rng,
    cfg: EvalConfig,
    mask_scores: MaskScores,
) -> dict:
    """One scene. With predicted masks, the mask metrics accumulate in ``mask_scores`` and
    the silhouette is scored against the *given* masks (the truth), not the predicted ones."""
    from autosweep_cad.pipeline.run import segmenter, trajectory_classifier

    row: dict = {"scene": name}
    t0 = time.perf_counter()
    try:
        given = read_masks(masks_dir, shape=photo.shape[:2])
        masks = given
        if cfg.masks == "predicted":
            try:
                seg = segmenter(cfg.refine)(photo)
            except NothingFoundError:
                mask_scores.add([(i.cls, i.mask) for i in given.instances], [])
                raise
            masks = seg.masks
            mask_scores.add(
                [(i.cls, i.mask) for i in given.instances],
                [(i.cls, i.mask, seg.scores[i.name]) for i in masks.instances],
            )
            row["mask_iou"] = {
                c: mask_iou(masks.union(masks.of(c)), given.union(given.of(c))) for c in MaskClass if given.of(c)
            }
        # The network's outlines are too rough for the far rims (ModelingOptions.for_masks).
        options = ModelingOptions.for_masks(cfg.masks == "predicted")
        res = model_from_masks(masks, focal_px=focal, classifier=trajectory_classifier(), options=options)
    except AutosweepError as err:
        return {**row, "status": "no_part" if err.exit_code == 3 else "error", "message": str(err)}
    seconds = time.perf_counter() - t0
    union = given.union()
    row.update(
        status="ok",
        iou=mask_iou(model_silhouette(res.graph), union),
        focal_px=res.focal_px,
        seconds=seconds,
        stages=res.seconds,
        parts=len(res.graph.parts),
        valid=_valid_and_watertight(res.graph),
        warnings=list(res.warnings),
    )
    if truth_pts is not None:
        row["err3d"] = chamfer_error(res.graph, truth_pts, rng)
    row["_graph"] = res.graph
    row["_photo"] = photo
    row["_masks"] = [(i.cls.value, i.mask) for i in masks.instances]
    return row


def _scenes(set_dir: Path) -> tuple[str, list[Path]]:
    if (set_dir / "index.json").is_file():
        return "synthetic", sorted(p for p in set_dir.glob("scene_*") if (p / "scene.json").is_file())
    folders = sorted(p for p in set_dir.iterdir() if p.is_dir() and (p / "masks").is_dir())
    if not folders:
        raise BadInputError(
            str(set_dir), "is neither an `autosweep synth` set (index.json) nor a folder of <name>/{image.*, masks/}"
        )
    return "real", folders


def evaluate(set_dir: Path, out: Path, cfg: EvalConfig = EvalConfig(), *, progress: bool = True) -> dict:
    """Score every scene of ``set_dir`` and write the report into ``out`` (atomically)."""
    from tqdm import tqdm

    from autosweep_cad.staging import staged_dir

    cfg.check()
    set_dir = Path(set_dir)
    if not set_dir.is_dir():
        raise BadInputError(str(set_dir), "no such folder")
    kind, scenes = _scenes(set_dir)
    if cfg.limit:
        scenes = scenes[: cfg.limit]
    rng = np.random.default_rng(0)
    mask_scores = MaskScores()
    rows = []
    for d in tqdm(scenes, desc="eval", unit="scene", disable=not progress):
        if kind == "synthetic":
            meta = json.loads((d / "scene.json").read_text())
            truth = load_graph(d / "parts.json")
            assert truth.camera is not None  # a synthetic scene is rendered through its graph's camera
            gt = np.load(d / "gt.npz")
            pts = surface_samples(gt["vertices"].astype(float), gt["faces"], SAMPLES, rng)
            photo = load_photo(d / "image.jpg")
            row = _score(
                d.name, photo, d / "masks", truth.camera.fx if cfg.known_camera else None, pts, rng, cfg, mask_scores
            )
            row.update(group=meta["group"], family=meta["family"], style=meta["style"])
            if "focal_px" in row:
                row["focal_err"] = abs(row["focal_px"] - truth.camera.fx) / truth.camera.fx
        else:
            image = next((p for p in sorted(d.iterdir()) if p.stem == "image"), None)
            if image is None:
                raise BadInputError(str(d), "has no image.* file")
            row = _score(d.name, load_photo(image), d / "masks", None, None, rng, cfg, mask_scores)
            row.update(group="real", family="real", style="photo")
        rows.append(row)
    summary = _summarize(rows)
    if cfg.masks == "predicted":
        summary["masks"] = mask_scores.summary()
    with staged_dir(Path(out)) as stage:
        _plots(rows, stage)
        public = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
        report = {
            "set": str(set_dir),
            "kind": kind,
            "known_camera": cfg.known_camera,
            "masks": cfg.masks,
            "refine": cfg.refine,
            "summary": summary,
            "rows": public,
        }
        (stage / "report.json").write_text(json.dumps(report, indent=1) + "\n")
        (stage / "report.md").write_text(_markdown(report))
    return report


def _summarize(rows: list[dict]) -> dict[str, dict]:
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[r["group"]].append(r)
        groups["all"].append(r)
    out = {}
    for g in sorted(groups, key=lambda x: (x == "all", x)):
        rs = groups[g]
        ok = [r for r in rs if r["status"] == "ok"]
        s = {
            "scenes": len(rs),
            "modeled": len(ok),
            "no_part": sum(r["status"] == "no_part" for r in rs),
            "errors": sum(r["status"] == "error" for r in rs),
        }
        if ok:
            s["iou_mean"] = statistics.mean(r["iou"] for r in ok)
            s["valid_rate"] = sum(r["valid"] for r in ok) / len(ok)
            s["seconds_per_part_median"] = statistics.median(r["seconds"] / max(r["parts"], 1) for r in ok)
            if all("err3d" in r for r in ok):
                s["err3d_median"] = statistics.median(r["err3d"] for r in ok)
                s["err3d_mean"] = statistics.mean(r["err3d"] for r in ok)
            if all("focal_err" in r for r in ok):
                s["focal_err_median"] = statistics.median(r["focal_err"] for r in ok)
            stages: dict[str, list[float]] = defaultdict(list)
            for r in ok:
                for k, v in r["stages"].items():
                    stages[k].append(v)
            s["stage_seconds_mean"] = {k: statistics.mean(v) for k, v in stages.items()}
        out[g] = s
    return out


def _fmt(v, pct=False) -> str:
    if v is None:
        return "—"
    return f"{100 * v:.2f}%" if pct else f"{v:.3f}"


def _markdown(report: dict) -> str:
    lines = [
        f"# Evaluation of `{report['set']}`",
        "",
        f"{report['kind']} set, focal length {'given (known camera)' if report['known_camera'] else 'estimated'}.",
        "",
        "| group | scenes | modeled | no part | errors | silhouette IoU | 3D error median | 3D error mean | focal error median | valid + watertight | s/part |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for g, s in report["summary"].items():
        if g == "masks":
            continue
        lines.append(
            f"| {g} | {s['scenes']} | {s['modeled']} | {s['no_part']} | {s['errors']} | {_fmt(s.get('iou_mean'))} | "
            f"{_fmt(s.get('err3d_median'), True)} | {_fmt(s.get('err3d_mean'), True)} | {_fmt(s.get('focal_err_median'), True)} | "
            f"{_fmt(s.get('valid_rate'), True)} | {_fmt(s.get('seconds_per_part_median'))} |"
        )
    masks = report["summary"].get("masks")
    if masks:
        classes = [c.value for c in MaskClass]
        lines += [
            "",
            f"Predicted masks (GeoNet, refinement {'on' if report.get('refine', True) else 'off'}) against the given ones:",
            "",
            "| measure | " + " | ".join(classes) + " | mean |",
            "|---|" + "---:|" * (len(classes) + 1),
        ]
        for key, label in (("iou", "mask IoU"), ("ap50", "AP@0.5"), ("ap70", "AP@0.7"), ("ap90", "AP@0.9")):
            lines.append(
                f"| {label} | "
                + " | ".join(_fmt(masks.get(f"{key}_{c}")) for c in classes)
                + f" | {_fmt(masks.get(f'{key}_mean'))} |"
            )
    overall = report["summary"].get("all", {}).get("stage_seconds_mean", {})
    if overall:
        lines += ["", "Mean seconds per stage: " + ", ".join(f"{k} {v:.3f}" for k, v in overall.items()) + "."]
    lines += ["", "![error histograms](errors.png)", "", "![worst scenes](worst.png)", ""]
    return "\n".join(lines)


def _plots(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    ok = [r for r in rows if r["status"] == "ok"]
    metrics = [("iou", "silhouette IoU"), ("err3d", "3D error"), ("focal_err", "focal error")]
    present = [(k, t) for k, t in metrics if any(k in r for r in ok)]
    fig, axes = plt.subplots(1, max(1, len(present)), figsize=(4 * max(1, len(present)), 3), squeeze=False)
    for ax, (k, title) in zip(axes[0], present):
        ax.hist([r[k] for r in ok if k in r], bins=20, color="#3A6EA5")
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=90)
    plt.close(fig)
    worst = sorted(ok, key=lambda r: r["iou"])[:WORST_SHOWN]
    tiles = []
    for r in worst:
        img = overlay(r["_photo"], r["_graph"], r["_masks"])
        tile = Image.fromarray(img).resize((256, round(256 * img.shape[0] / img.shape[1])))
        canvas = Image.new("RGB", (256, 256), (255, 255, 255))
        canvas.paste(tile, (0, 0))
        tiles.append(np.asarray(canvas))
    if tiles:
        Image.fromarray(np.concatenate(tiles, axis=1)).save(out / "worst.png")
