"""Benchmark: the sweep's image-edge term (paper §5.4) on true and degraded masks.

    python bench/bench_edge_term.py [--count 40] [--seed 101] [--set DIR]
        [--degrade true dilate3 erode2 stage1 predicted] [--real ../shared/dev-real]

Fits every scene of the seeded synthetic set `autosweep synth COUNT --seed SEED --size 256`
(made in ``--set``, or a temporary folder, and reused when it is there) twice, with its
masks alone and with the photo's edge map too (``fit_parts(edges=...)``), the focal
length given, after degrading the true masks the way predicted masks err:

- ``true``: as rendered (the edge term must not hurt here);
- ``dilateN`` / ``erodeN``: every instance grown or shrunk by N px (a 3x3 cross, N times);
- ``stage1``: the refinement network's training degradation
  (:func:`recognition.training.refine_job.degrade`: a coarser grid, blur, a pixel of
  width either way, a little warp), thresholded at 0.5, seeded per scene and instance;
- ``predicted``: GeoNet's masks for the photo (the shipped weights, with refinement).

Scores, against the *true* masks and surface: the silhouette IoU and the 3D error (the
evaluation kit's Chamfer-L1 after the best scale, over the diagonal). ``--real``: the
real photos' hand-drawn masks, degraded alike (silhouette IoU only; evaluation only,
no constant is tuned on them; ``predicted`` there is GeoNet's masks for the photo, the
case the term is for). Writes bench/results/edge_term.json and prints one Markdown
table per degradation.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def degraded(masks, how: str, seed: int, photo: np.ndarray):
    """The mask set ``masks`` degraded by ``how`` (see the module's docstring)."""
    import cv2

    from recognition.masks import Instance, MaskSet

    if how == "true":
        return masks
    if how == "predicted":
        from autosweep_cad.pipeline.run import segmenter

        return segmenter(True)(photo).masks
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    out = []
    for n, inst in enumerate(masks.instances):
        m = inst.mask.astype(np.uint8)
        if how.startswith("dilate"):
            m = cv2.dilate(m, cross, iterations=int(how[len("dilate") :]))
        elif how.startswith("erode"):
            m = cv2.erode(m, cross, iterations=int(how[len("erode") :]))
        elif how == "stage1":
            from recognition.training.refine_job import degrade

            m = (degrade(inst.mask, np.random.default_rng((seed, n))) >= 0.5).astype(np.uint8)
        else:
            raise SystemExit(f"unknown degradation {how!r}")
        if m.any():
            out.append(Instance(inst.cls, inst.number, m > 0, inst.source))
    return MaskSet(masks.width, masks.height, tuple(out), masks.warnings)


def edge_map(photo: np.ndarray) -> np.ndarray:
    """The map a photo run passes to the modeling stage (``fit_mask_set``)."""
    from autosweep_cad.pipeline.run import photo_edges

    return photo_edges(photo)


def score(masks, truth_union, focal, edges, truth_pts, rng) -> dict:
    """One fit: silhouette IoU against the true masks, and the 3D error when there is a truth."""
    from autosweep_cad.errors import AutosweepError
    from autosweep_cad.pipeline.evaluate import chamfer_error
    from autosweep_cad.pipeline.preview import model_silhouette
    from autosweep_cad.pipeline.run import trajectory_classifier
    from recognition.metrics import mask_iou
    from recognition.modeling import fit_parts, graph_from_fit

    t0 = time.perf_counter()
    try:
        fit = fit_parts(masks, focal_px=focal, classifier=trajectory_classifier(), edges=edges)
        graph = graph_from_fit(fit).graph
    except AutosweepError as err:
        return {"status": "failed", "message": str(err)}
    row = {"status": "ok", "iou": mask_iou(model_silhouette(graph), truth_union), "fit_s": time.perf_counter() - t0}
    if truth_pts is not None:
        row["err3d"] = chamfer_error(graph, truth_pts, rng)
    return row


def synthetic(set_dir: Path, count: int, seed: int, kinds: list[str], groups: list[str] | None = None) -> list[dict]:
    from tqdm import tqdm

    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.evaluate import SAMPLES, surface_samples
    from recognition.masks import load_photo, read_masks
    from recognition.synth.engine import SynthConfig, generate

    generate(SynthConfig(count=count, seed=seed, size=256), set_dir, progress=False)
    rows = []
    scenes = sorted(p for p in set_dir.glob("scene_*") if (p / "scene.json").is_file())[:count]
    for i, d in enumerate(tqdm(scenes, desc="edge term", unit="scene")):
        meta = json.loads((d / "scene.json").read_text())
        if groups and meta["group"] not in groups:
            continue
        truth = load_graph(d / "parts.json")
        assert truth.camera is not None
        gt = np.load(d / "gt.npz")
        photo = load_photo(d / "image.jpg")
        given = read_masks(d / "masks", shape=photo.shape[:2])
        union = given.union()
        edges = edge_map(photo)
        for how in kinds:
            masks = degraded(given, how, i, photo)
            for mode, e in (("mask", None), ("edges", edges)):
                # The same surface samples for both fits of a scene.
                rng = np.random.default_rng(i)
                pts = surface_samples(gt["vertices"].astype(float), gt["faces"], SAMPLES, rng)
                row = score(masks, union, truth.camera.fx, e, pts, rng)
                rows.append({"scene": d.name, "group": meta["group"], "degrade": how, "mode": mode, **row})
    return rows


def real(folder: Path, kinds: list[str]) -> list[dict]:
    from recognition.masks import load_photo, read_masks

    rows = []
    for i, d in enumerate(sorted(p for p in folder.iterdir() if (p / "masks").is_dir())):
        photo = load_photo(d / "image.jpg")
        given = read_masks(d / "masks", shape=photo.shape[:2])
        edges = edge_map(photo)
        for how in kinds:
            masks = degraded(given, how, 1000 + i, photo)
            for mode, e in (("mask", None), ("edges", edges)):
                row = score(masks, given.union(), None, e, None, None)
                rows.append({"scene": d.name, "group": "real", "degrade": how, "mode": mode, **row})
    return rows


def summary(rows: list[dict]) -> dict:
    """Per degradation and group (and ``all``, the synthetic groups): each mode's mean
    IoU and 3D error median / mean over the scenes both modes fitted, and how many scenes
    the edges made better or worse in 3D (by more than 0.05 points)."""
    out: dict = {}
    for how in dict.fromkeys(r["degrade"] for r in rows):
        sel = [r for r in rows if r["degrade"] == how]
        groups = ["all", *sorted({r["group"] for r in sel})]
        out[how] = {}
        for g in groups:
            pairs: dict[str, dict] = {}
            for r in sel:
                if (g == r["group"] or (g == "all" and r["group"] != "real")) and r["status"] == "ok":
                    pairs.setdefault(r["scene"], {})[r["mode"]] = r
            both = [p for p in pairs.values() if len(p) == 2]
            if not both:
                continue
            s: dict = {"scenes": len(both)}
            for mode in ("mask", "edges"):
                s[f"iou_{mode}"] = statistics.mean(p[mode]["iou"] for p in both)
                if all("err3d" in p[mode] for p in both):
                    s[f"err3d_median_{mode}"] = statistics.median(p[mode]["err3d"] for p in both)
                    s[f"err3d_mean_{mode}"] = statistics.mean(p[mode]["err3d"] for p in both)
            if all("err3d" in p["mask"] for p in both):
                d = [p["edges"]["err3d"] - p["mask"]["err3d"] for p in both]
                s["better_3d"] = sum(x < -5e-4 for x in d)
                s["worse_3d"] = sum(x > 5e-4 for x in d)
            out[how][g] = s
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=40, help="synthetic scenes (0: the real photos alone)")
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--set", type=Path, default=None, help="where the synthetic set is made (and reused)")
    ap.add_argument("--degrade", nargs="+", default=["true", "dilate3", "erode2", "stage1", "predicted"])
    ap.add_argument("--groups", nargs="+", default=None, help="only these evaluation groups (default: all)")
    ap.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "dev-real")
    ap.add_argument("--out", type=Path, default=RESULTS / "edge_term.json")
    args = ap.parse_args()
    rows: list[dict] = []
    if args.count == 0:
        pass  # the real photos alone
    elif args.set is None:
        with tempfile.TemporaryDirectory() as tmp:
            rows = synthetic(Path(tmp), args.count, args.seed, args.degrade, args.groups)
    else:
        rows = synthetic(args.set, args.count, args.seed, args.degrade, args.groups)
    if args.real.is_dir():
        rows += real(args.real, args.degrade)
    table = summary(rows)
    out = {"set": f"autosweep synth {args.count} --seed {args.seed} --size 256", "summary": table}
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    for how, groups in table.items():
        print(f"\n{how}:\n")
        print(
            "| group | scenes | IoU mask | IoU edges | 3D median mask | 3D median edges | 3D mean mask | 3D mean edges | better / worse |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for g, s in groups.items():
            pct = lambda k, s=s: f"{100 * s[k]:.2f}%" if k in s else "—"  # noqa: E731
            bw = f"{s['better_3d']} / {s['worse_3d']}" if "better_3d" in s else "—"
            print(
                f"| {g} | {s['scenes']} | {s['iou_mask']:.3f} | {s['iou_edges']:.3f} | {pct('err3d_median_mask')} | "
                f"{pct('err3d_median_edges')} | {pct('err3d_mean_mask')} | {pct('err3d_mean_edges')} | {bw} |"
            )


if __name__ == "__main__":
    main()
