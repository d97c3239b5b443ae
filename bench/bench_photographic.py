"""Benchmark: recognition on photographic scenes and on real photos (issue 15).

    python bench/bench_photographic.py [--geonet PATH] [--refine PATH] [--no-objectness] [--no-fine]
                                       [--looks SCORE|off] [--tag NAME] [--count 200] [--seed 9000]
                                       [--default-count 200] [--size 256] [--data DIR]
                                       [--real ../shared/dev-real] [--wild ../shared/dev-wild]

Scores one GeoNet checkpoint (default: the shipped one; ``--geonet`` another, e.g. the
previous release's, to put the two side by side), with the shipped refinement and
objectness model (``--no-objectness``: without it, as before issue 15's objectness) and
stage 1's fine pass for small objects (``--no-fine``: without it, as before) and its
looks at objects apart as shipped (``--looks``: another seed score, or ``off``), on:

1. held-out photographic scenes (``autosweep synth COUNT --seed SEED --style
   photographic``, a seed no network saw; needs the photo library): mean mask IoU,
   AP@0.5/0.7/0.9 and false parts per photo (an instance with less than half of its
   pixels on any object: backdrop, table, distractor), empty photos included;
2. held-out default-style scenes (``autosweep synth DEFAULT_COUNT --seed 3000``, the set
   the README's recognition table has always used), so nothing silently regresses;
3. ``--real`` (evaluation only): body and profile IoU per photo against the given masks,
   and the silhouette IoU of the model built from the predicted masks;
4. ``--wild`` (real photos without masks, evaluation only): instances found per photo,
   and a contact sheet of the tinted masks beside the model's overlay, to judge by eye;
   written to bench/results/recognition-wild/ and never committed (the photos are not ours).

``--size`` generates both sets at another side than the 256 px the networks were trained
at (640: an ordinary photo's, where the looks at objects apart can add detail). The
generated sets go to a temporary folder, or to ``--data DIR``, where they are kept
for the next run. Writes bench/results/photographic[-TAG].json and prints the Markdown rows the README quotes.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_recognition import score_set

from recognition.masks import MaskSet, load_photo, read_masks, write_masks
from recognition.metrics import mask_iou
from recognition.synth.engine import SynthConfig, generate
from recognition.vision.scales import FINE_SIDE
from recognition.vision.segment import LOOKS, Segmenter

#: Tints of the four mask classes on the contact sheet.
TINT = {
    "cylinder_body": (0, 160, 255),
    "cuboid_body": (255, 140, 0),
    "cylinder_profile": (0, 230, 90),
    "cuboid_profile": (230, 0, 200),
}


def _scenes(cfg: SynthConfig, where: Path) -> list[Path]:
    generate(cfg, where, progress=False)
    return sorted(p for p in where.glob("scene_*") if (p / "scene.json").is_file())


def _model(photo: Path, masks: MaskSet, tmp: Path):
    """The automatic run's model, built from these predicted masks (the same modeling
    ``autosweep run`` does after segmenting)."""
    from autosweep_cad.pipeline.run import run_with_masks

    mdir = tmp / "masks"
    write_masks(masks, mdir)
    return run_with_masks(photo, mdir, tmp / "out")


def real_photos(real: Path, seg: Segmenter, tmp: Path) -> list[dict]:
    from autosweep_cad.pipeline.preview import model_silhouette

    rows = []
    for d in sorted(p for p in real.iterdir() if (p / "masks").is_dir()):
        image = next(p for p in sorted(d.iterdir()) if p.stem == "image")
        photo = load_photo(image)
        given = read_masks(d / "masks", shape=photo.shape[:2])
        row: dict = {"photo": d.name, "size": f"{photo.shape[1]}x{photo.shape[0]}"}
        try:
            s = seg(photo)
            row["body_iou"] = round(mask_iou(s.masks.union(s.masks.bodies), given.union(given.bodies)), 4)
            row["profile_iou"] = round(mask_iou(s.masks.union(s.masks.profiles), given.union(given.profiles)), 4)
            res = _model(image, s.masks, tmp / d.name)
            row["model_iou"] = round(mask_iou(model_silhouette(res.graph), given.union()), 4)
            row["parts"] = len(res.graph.parts)
            row["status"] = "ok"
        except Exception as err:  # a benchmark row, not a crash: say what happened
            row.update(status="error", message=f"{type(err).__name__}: {err}")
        rows.append(row)
    return rows


def _tinted(photo: np.ndarray, masks: MaskSet) -> np.ndarray:
    out = photo.astype(float).copy()
    for inst in masks.instances:
        out[inst.mask] = 0.45 * out[inst.mask] + 0.55 * np.array(TINT[inst.cls.value])
    return out.astype(np.uint8)


def wild_photos(wild: Path, seg: Segmenter, tmp: Path, sheet: Path) -> list[dict]:
    from PIL import Image

    rows, tiles = [], []
    for d in sorted(p for p in wild.iterdir() if p.is_dir()):
        image = next((p for p in sorted(d.iterdir()) if p.stem == "image"), None)
        if image is None:
            continue
        photo = load_photo(image)
        row: dict = {"photo": d.name, "size": f"{photo.shape[1]}x{photo.shape[0]}"}
        overlay = np.zeros_like(photo)
        try:
            s = seg(photo)
            row["instances"] = {c: sum(1 for i in s.masks.instances if i.cls.value == c) for c in TINT}
            tinted = _tinted(photo, s.masks)
            res = _model(image, s.masks, tmp / d.name)
            row.update(status="ok", parts=len(res.graph.parts))
            overlay = np.asarray(Image.open(tmp / d.name / "out" / "overlay.png").convert("RGB"))
        except Exception as err:
            row.update(status="error", message=f"{type(err).__name__}: {err}")
            tinted = photo
        rows.append(row)
        h = 240
        pair = [Image.fromarray(a).resize((round(a.shape[1] * h / a.shape[0]), h)) for a in (tinted, overlay)]
        tiles.append(np.concatenate([np.asarray(p) for p in pair], 1))
    if tiles:
        width = max(t.shape[1] for t in tiles)
        tiles = [np.pad(t, ((0, 4), (0, width - t.shape[1]), (0, 0))) for t in tiles]
        sheet.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.concatenate(tiles, 0)).save(sheet)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--geonet", type=Path, default=None, help="GeoNet checkpoint (default: the shipped one)")
    ap.add_argument("--refine", type=Path, default=None, help="refinement checkpoint (default: the shipped one)")
    ap.add_argument("--no-objectness", action="store_true", help="keep every instance the network finds")
    ap.add_argument("--no-fine", action="store_true", help="stage 1 without its fine pass for small objects")
    ap.add_argument(
        "--looks",
        default=None,
        help="seed score of stage 1's looks at objects apart (recognition.vision.looks; default: the shipped"
        " setting, 'off': none)",
    )
    ap.add_argument("--tag", default="", help="suffix of the result file (e.g. previous)")
    ap.add_argument(
        "--data", type=Path, default=None, help="keep the generated sets here (default: a temporary folder)"
    )
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=9000)
    ap.add_argument("--default-count", type=int, default=200)
    ap.add_argument("--size", type=int, default=256, help="the generated photos' side (ordinary photos: 640)")
    ap.add_argument("--photos", type=Path, default=ROOT / "data" / "photos")
    ap.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "dev-real")
    ap.add_argument("--wild", type=Path, default=ROOT.parent / "shared" / "dev-wild")
    args = ap.parse_args()
    seg = Segmenter(
        geonet=args.geonet,
        refine=args.refine,
        objectness=False if args.no_objectness else None,
        fine_side=None if args.no_fine else FINE_SIDE,
        looks=LOOKS if args.looks is None else None if args.looks == "off" else float(args.looks),
    )
    tag = f"-{args.tag}" if args.tag else ""
    out: dict = {
        "geonet": str(args.geonet or "shipped"),
        "refine": str(args.refine or "shipped"),
        "objectness": not args.no_objectness,
        "fine_pass": not args.no_fine,
        "looks": seg.looks,
    }
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sets = args.data or tmp
        # The sets' folders and commands as before at the default size.
        at, flag = ("", "") if args.size == 256 else (f"_{args.size}", f" --size {args.size}")
        if args.count:
            cfg = SynthConfig(args.count, args.seed, size=args.size, style="photographic", photos=str(args.photos))
            out["photographic"] = {
                "set": f"autosweep synth {args.count} --seed {args.seed}{flag} --style photographic",
                **score_set(_scenes(cfg, sets / f"photo_{args.count}_{args.seed}{at}"), seg),
            }
        if args.default_count:
            cfg = SynthConfig(args.default_count, 3000, size=args.size)
            out["default"] = {
                "set": f"autosweep synth {args.default_count} --seed 3000{flag}",
                **score_set(_scenes(cfg, sets / f"default_{args.default_count}_3000{at}"), seg),
            }
        if args.real.is_dir():
            out["real"] = real_photos(args.real, seg, tmp / "real")
        if args.wild.is_dir():
            sheet = RESULTS / "recognition-wild" / f"contact{tag}.png"
            out["wild"] = wild_photos(args.wild, seg, tmp / "wild", sheet)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"photographic{tag}.json").write_text(json.dumps(out, indent=1) + "\n")
    _print(out)


def _print(out: dict) -> None:
    for key in ("photographic", "default"):
        if key in out:
            s = out[key]
            print(
                f"| {s['set']} | {s['iou_mean']:.3f} | {s['ap50_mean']:.3f} | {s['ap70_mean']:.3f} | "
                f"{s['ap90_mean']:.3f} | {s['false_parts_per_photo']:.2f} |"
            )
    for r in out.get("real", []):
        if r["status"] == "ok":
            print(f"| {r['photo']} | {r['body_iou']:.3f} | {r['profile_iou']:.3f} | {r['model_iou']:.3f} |")
        else:
            print(f"| {r['photo']} | {r['status']}: {r['message']} |")
    for r in out.get("wild", []):
        print(f"| {r['photo']} | {r['size']} | {r.get('instances')} | {r.get('parts', '-')} | {r['status']} |")


if __name__ == "__main__":
    main()
