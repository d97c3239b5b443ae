"""The ``autosweep`` command: one entry point, one subcommand per job.

A thin layer over the library. Heavy imports (numpy, OpenCascade) happen inside the
command functions, so ``autosweep --help`` starts fast. Every user mistake ends in one
``error: ...`` line on stderr and an exit status from :class:`ExitCode`; ``--debug``
shows the traceback as well.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from autosweep_cad import __version__
from autosweep_cad.errors import AutosweepError, BadInputError, ExitCode

EPILOG = """\
examples:
  autosweep build samples/mug.json -o out/mug     build a part graph into STEP/STL/3MF/GLB
  autosweep build samples/tap.json -o out/tap --formats step,stl
  autosweep edit samples/mug.json -o out/mug2 --set body_0.profile.radius=30
  autosweep print samples/mug.json -o out/cup --shell 2   one watertight, hollow solid to slice
  autosweep run photo.jpg --masks masks/ -o out/p  photo + part masks -> editable CAD
  autosweep synth 200 -o data/bench --seed 7       render 200 synthetic scenes with ground truth

exit status: 0 done, 1 internal error, 2 bad input, 3 nothing found
"""


def _common(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    # Subcommands take the flags too; SUPPRESS keeps them from resetting the top level's.
    default = False if top else argparse.SUPPRESS
    parser.add_argument("--debug", action="store_true", default=default, help="show the traceback of an error")
    parser.add_argument("-q", "--quiet", action="store_true", default=default, help="print nothing but errors")


def _formats(text: str):
    from autosweep_cad.files.export import Format

    names = [t.strip().lower() for t in text.split(",") if t.strip()]
    valid = {f.value: f for f in Format}
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown format '{bad[0] if bad else text}' (choose from {', '.join(valid)})")
    return [valid[n] for n in names]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="autosweep",
        description="One photograph of a human-made object in, editable CAD out.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"autosweep {__version__}")
    _common(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (
        _add_build,
        _add_edit,
        _add_print,
        _add_run,
        _add_eval,
        _add_synth,
        _add_batch,
        _add_train,
        _add_studio,
    ):
        add(sub)
    return parser


def _add_build(sub) -> None:
    p = sub.add_parser(
        "build",
        help="build a part graph (JSON) into STEP, STL, 3MF, GLB",
        description="Build every part of a part graph as a B-rep solid and export the model.",
        epilog="example:\n  autosweep build samples/mug.json -o out/mug\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("graph", type=Path, metavar="GRAPH.json", help="part graph file (schema autosweep.partgraph/1)")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument(
        "--formats",
        type=_formats,
        default=None,
        metavar="LIST",
        help="comma-separated subset of step,stl,3mf,glb,json,py (default: all; py = the build123d and CadQuery scripts)",
    )
    _common(p)
    p.set_defaults(func=cmd_build)


def _add_edit(sub) -> None:
    p = sub.add_parser(
        "edit",
        help="edit a part graph (--set PATH=VALUE, --op NAME:PART[:ARGS]) and rebuild it",
        description="Apply edits in the order given, check the result, then build it and write the same "
        "files as `autosweep build` (parts.json is the edited graph). Nothing is written if an edit is bad.",
        epilog="examples:\n  autosweep edit samples/mug.json -o out/mug2 --set body_0.profile.radius=30\n"
        "  autosweep edit samples/mug.json -o out/mug3 --op height:body_0:120 --op swap:body_0\n\noperations:\n"
        + "".join(f"  {usage}\n" for usage in _edit_usages()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("graph", type=Path, metavar="GRAPH.json", help="part graph file")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument(
        "--set",
        dest="edits",
        action=_EditAction,
        default=[],
        metavar="PATH=VALUE",
        help="set a field, e.g. body_0.profile.radius=30 (repeatable)",
    )
    p.add_argument(
        "--op",
        dest="edits",
        action=_EditAction,
        default=[],
        metavar="OP",
        help="a named operation, e.g. scale:body_0:1.5 (repeatable; see below)",
    )
    p.add_argument("--formats", type=_formats, default=None, metavar="LIST", help="as for build (default: all)")
    _common(p)
    p.set_defaults(func=cmd_edit)


def _add_print(sub) -> None:
    p = sub.add_parser(
        "print",
        help="prepare a part graph for 3D printing: one fused solid on the bed, optionally hollow",
        description="Fuse the parts into one watertight solid standing on the bed (z = 0), in mm; --shell hollows it "
        "(cups, mugs and vases stay open at the top). Reports walls thinner than --min-wall. Writes print.stl, "
        "print.3mf (one object, parts named) and print.json (the report).",
        epilog="examples:\n  autosweep print samples/mug.json -o out/mug-print\n  autosweep print samples/mug.json -o out/mug-cup --shell 2\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("graph", type=Path, metavar="GRAPH.json", help="part graph file")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument(
        "--shell", type=float, default=None, metavar="MM", help="hollow with this wall thickness (default: solid)"
    )
    p.add_argument(
        "--base",
        choices=["auto", "none"],
        default="auto",
        help="auto: cut a flat base where too little touches the bed (default auto)",
    )
    p.add_argument("--closed", action="store_true", help="with --shell: keep the top of a vessel closed")
    p.add_argument(
        "--min-wall",
        type=float,
        default=0.8,
        metavar="MM",
        help="report walls and features thinner than this (default 0.8)",
    )
    _common(p)
    p.set_defaults(func=cmd_print)


def _add_run_options(p: argparse.ArgumentParser, *, every_photo: bool) -> None:
    """The camera and size options `run` and `batch` share (checked by :func:`_check_run_options`).

    The help texts differ only in saying whether a value holds for one photo or for each.
    """
    cam = p.add_mutually_exclusive_group()
    if every_photo:
        focal_help, fov_help, size_help = "if known (every photo)", "if known (every photo)", "each model"
    else:
        focal_help, fov_help, size_help = (
            "if known (default: the photo's EXIF 35 mm equivalent, else estimated)",
            "if known",
            "the model",
        )
    cam.add_argument("--focal-px", type=float, metavar="F", help=f"focal length in pixels, {focal_help}")
    cam.add_argument("--fov", type=float, metavar="DEG", help=f"vertical field of view in degrees, {fov_help}")
    p.add_argument(
        "--size", type=float, default=100.0, metavar="MM", help=f"largest dimension of {size_help} in mm (default 100)"
    )
    p.add_argument(
        "--min-confidence",
        type=float,
        metavar="C",
        help="drop parts whose confidence (0..1, in parts.json) is below C; no part left ends with exit 3",
    )


def _add_run(sub) -> None:
    p = sub.add_parser(
        "run",
        help="photo (+ part masks) -> part graph -> CAD (fully automatic without --masks)",
        description="Recover every part of the object in PHOTO and write model.step, model.stl, "
        "model.3mf, model.glb, parts.json (with each part's confidence), overlay.png, preview.png and masks/. Without --masks the part masks are "
        "predicted by the shipped GeoNet; with --masks the network is skipped.",
        epilog="examples:\n  autosweep run samples/mug.jpg -o out/mug\n  autosweep run samples/mug.jpg --box 100,90,400,420 -o out/mug\n"
        "  autosweep run photo.jpg --masks photo_masks/ -o out/photo\n"
        "  autosweep run photo.jpg --masks labels.json --fov 45 -o out/photo --size 120\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("photo", type=Path, metavar="PHOTO", help="the photograph (JPEG, PNG, WebP, TIFF, BMP)")
    p.add_argument(
        "--masks",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of <class>_<k>.png masks, or a COCO .json (default: predict them)",
    )
    p.add_argument(
        "--box",
        default=None,
        metavar="X0,Y0,X1,Y1",
        help="recognize only the object inside this box, in pixels of the photo as displayed (x right, y down; "
        "X1 and Y1 exclusive, as a crop box); it must lie inside the photo and be at least 8 px a side. "
        "With --masks it keeps the given masks that lie mostly inside it, clipped to it",
    )
    p.add_argument(
        "--no-refine", dest="refine", action="store_false", help="skip GeoNet's boundary refinement (stage 2)"
    )
    p.add_argument(
        "--no-objectness",
        dest="objectness",
        action="store_false",
        help="keep every part the network finds, also those the objectness test takes for background",
    )
    p.add_argument(
        "--print",
        dest="to_print",
        action="store_true",
        help="also prepare a 3D print into OUT/print/ (as `autosweep print`)",
    )
    p.add_argument(
        "--shell",
        type=float,
        default=None,
        metavar="MM",
        help="with --print: hollow the print with this wall (default solid)",
    )
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="output folder")
    _add_run_options(p, every_photo=False)
    _common(p)
    p.set_defaults(func=cmd_run)


def _add_eval(sub) -> None:
    p = sub.add_parser(
        "eval",
        help="score the modeling stage on a synthetic set or on real photos with masks",
        description="Run the pipeline on every scene of SET_DIR (an `autosweep synth` folder, or a folder "
        "of <name>/{image.*, masks/}) and write report.md, report.json, errors.png and worst.png.",
        epilog="example:\n  autosweep synth 200 -o data/bench --seed 7 && autosweep eval data/bench -o out/eval\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("set_dir", type=Path, metavar="SET_DIR")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="report folder")
    p.add_argument(
        "--masks", default="given", choices=["given", "predicted"], help="which masks to model from (default given)"
    )
    p.add_argument("--known-camera", action="store_true", help="give the true focal length instead of estimating it")
    p.add_argument(
        "--no-refine",
        dest="refine",
        action="store_false",
        help="with --masks predicted: skip GeoNet's boundary refinement",
    )
    p.add_argument("--limit", type=int, default=None, metavar="N", help="only the first N scenes")
    _common(p)
    p.set_defaults(func=cmd_eval)


def _add_synth(sub) -> None:
    p = sub.add_parser(
        "synth",
        help="render synthetic scenes with ground truth (training and evaluation data)",
        description="Render N procedural objects in randomized scenes, each with its photo, "
        "part masks, part graph, camera, depth, edges and mesh. Deterministic for a seed.",
        epilog="example:\n  autosweep synth 200 -o data/bench --seed 7\n\nformat: docs/synthetic-data.md\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("count", type=int, metavar="N", help="number of scenes")
    p.add_argument(
        "-o", "--out", type=Path, required=True, metavar="DIR", help="output folder (existing scenes are kept)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the whole set (default 0)")
    p.add_argument("--size", type=int, default=256, help="image width and height in pixels (default 256)")
    p.add_argument(
        "--families",
        type=lambda t: tuple(x.strip() for x in t.split(",") if x.strip()),
        default=(),
        metavar="LIST",
        help="comma-separated families (default: all)",
    )
    p.add_argument("--supersample", type=int, default=1, help="antialiasing factor 1..4 (default 1)")
    p.add_argument("--no-clutter", dest="clutter", action="store_false", help="leave out distractor objects")
    p.add_argument(
        "--busy",
        action="store_true",
        help="frame scenes as real photos often are: close-ups the frame cuts, a second object beside the first",
    )
    p.add_argument(
        "--style",
        choices=("default", "photographic"),
        default="default",
        help="photographic: real photos and textures around the objects, product shots, small and several objects, "
        "empty photos (needs the photo library: python -m recognition.synth.library)",
    )
    p.add_argument(
        "--photos",
        type=Path,
        default=Path("data/photos"),
        metavar="DIR",
        help="the photo library (default data/photos)",
    )
    p.add_argument(
        "--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default: 2 or the cores there are)"
    )
    _common(p)
    p.set_defaults(func=cmd_synth)


def _add_batch(sub) -> None:
    p = sub.add_parser(
        "batch",
        help="run many photos (with masks) through `autosweep run` on a Dask cluster, resumable",
        description="Run every photo of INPUT... into OUT/<name>/ as `autosweep run` would, and write one "
        "line per photo to OUT/batch.jsonl. INPUT is a photo, a folder of photos or scene folders "
        "(an `autosweep synth` set), or a .txt list of photos. Exit 0 when every photo succeeded, 1 when some did not.",
        epilog="examples:\n  autosweep batch data/bench -o out/batch --workers 2\n"
        "  autosweep batch photos/ --masks-root masks/ -o out/batch --resume\n"
        "  autosweep batch photos.txt --masks-root masks/ -o /shared/out --scheduler tcp://10.0.0.5:8786\n\n"
        "masks of a photo <name>: --masks-root DIR/<name>/masks/, DIR/<name>/ or DIR/<name>.json;\n"
        "without it, masks/ beside a photo named image.* (the `autosweep synth` scene layout)\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("inputs", type=Path, nargs="+", metavar="INPUT", help="photos, folders or .txt lists of photos")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="local worker processes (default: 2 or the cores there are)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing dask.distributed scheduler, e.g. tcp://host:8786, instead of a local cluster",
    )
    p.add_argument(
        "--masks-root",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder with the masks of every photo, by photo name",
    )
    p.add_argument("--resume", action="store_true", help="keep the photos already complete in OUT and run the rest")
    _add_run_options(p, every_photo=True)
    _common(p)
    p.set_defaults(func=cmd_batch)


def _add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train a recognition network on `autosweep synth` data (CPU)",
        description="Train GeoNet (segmentation), its refinement or the straight/curved classifier from a TOML "
        "config; writes the checkpoint, log.jsonl and curves.png into the config's out folder.",
        epilog="example:\n  autosweep synth 5000 -o data/train --seed 1000 && autosweep synth 300 -o data/val --seed 2000\n"
        "  autosweep train --config recognition/training/configs/geonet.toml\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config", type=Path, default=None, metavar="FILE", help="TOML config (default: the built-in GeoNet config)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="override the config's out folder")
    p.add_argument("--steps", type=int, default=None, help="override the config's step count")
    p.add_argument("--seed", type=int, default=None, help="override the config's seed")
    _common(p)
    p.set_defaults(func=cmd_train)


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text)


def cmd_build(args: argparse.Namespace) -> int:
    from functools import partial

    from autosweep_cad.files.export import Format, write_outputs
    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.preview import write_preview
    from autosweep_cad.solids.build import build_model
    from autosweep_cad.staging import check_output_dir

    t0 = time.perf_counter()
    graph = load_graph(args.graph)
    check_output_dir(args.out)
    model = build_model(graph)
    t1 = time.perf_counter()
    # preview.png comes with the full set; a --formats subset gets only the files it names.
    preview = None if args.formats else partial(write_preview, model.graph, from_camera=False)
    written = write_outputs(model, args.out, args.formats or list(Format), extra=preview)
    t2 = time.perf_counter()
    _say(args, f"built {len(model.parts)} part(s) of '{graph.name}' in {t1 - t0:.2f} s, exported in {t2 - t1:.2f} s")
    for path in written:
        _say(args, f"  {path}")
    return ExitCode.OK


class _EditAction(argparse.Action):
    """--set and --op share one list, so edits apply in the order given."""

    def __call__(self, parser, namespace, values, option_string=None):
        edits = list(getattr(namespace, self.dest, None) or [])
        edits.append(("set" if option_string == "--set" else "op", values))
        setattr(namespace, self.dest, edits)


#: ``autosweep edit --op`` spellings, for the help text (edit.py loads numpy, so the help
#: keeps its own copy; a test checks that it names every operation of edit.OPERATIONS).
EDIT_OPERATIONS = (
    "scale:PART:FACTOR               uniform, with the part's children",
    "stretch:PART:FACTOR             along the axis only",
    "length:PART:MM                  axis arc length",
    "height:PART:MM                  extent along Z",
    "size:PART:radius=MM | width=MM,height=MM[,angle_deg=DEG]",
    "taper:PART:RATIO | S0,S1,...    end/start scale, or the scale law",
    "bend:PART:DEGREES               the axis into an arc (0 straightens)",
    "straighten:PART",
    "move:PART:DX,DY,DZ              with the part's children",
    "rotate:PART:AXIS:DEGREES[:X,Y,Z]  AXIS x, y, z or ax,ay,az; about X,Y,Z (default: the first point)",
    "swap:PART[:radius=MM | width=MM,height=MM]   circle <-> rectangle",
    "duplicate:PART:NEW[:DX,DY,DZ]",
    "delete:PART",
    "add:PART.json | add:{...part JSON...}",
)


def _edit_usages() -> tuple[str, ...]:
    return EDIT_OPERATIONS


def cmd_edit(args: argparse.Namespace) -> int:
    from functools import partial

    from autosweep_cad.edit import edit_graph
    from autosweep_cad.files.export import Format, write_outputs
    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.preview import write_preview
    from autosweep_cad.solids.build import build_model
    from autosweep_cad.staging import check_output_dir

    graph = load_graph(args.graph)
    check_output_dir(args.out)
    if not args.edits:
        raise BadInputError("edit", "no edits given (use --set PATH=VALUE or --op OP)")
    edited = edit_graph(graph, args.edits)
    model = build_model(edited)
    preview = None if args.formats else partial(write_preview, model.graph, from_camera=False)  # as in cmd_build
    written = write_outputs(model, args.out, args.formats or list(Format), extra=preview)
    _say(args, f"{len(args.edits)} edit(s) applied to '{graph.name}', {len(model.parts)} part(s) built")
    for path in written:
        _say(args, f"  {path}")
    return ExitCode.OK


def cmd_print(args: argparse.Namespace) -> int:
    from autosweep_cad.graph import load_graph
    from autosweep_cad.solids.printing import PrintOptions, prepare_print
    from autosweep_cad.staging import check_output_dir

    graph = load_graph(args.graph)
    check_output_dir(args.out)
    options = PrintOptions(
        shell_mm=args.shell, base=args.base, open_top=not args.closed, min_wall_mm=args.min_wall
    ).check()
    report = prepare_print(graph, args.out, options)
    for w in report.thin:
        print(f"warning: {w}", file=sys.stderr)
    _say(args, report.summary())
    for path in report.files:
        _say(args, f"  {path}")
    return ExitCode.OK


def _check_run_options(args: argparse.Namespace) -> None:
    """The camera and size options of `run` and `batch` (added by :func:`_add_run_options`)."""
    import math

    if not (0 < args.size < 1e5 and math.isfinite(args.size)):
        raise BadInputError("--size", f"must be a positive length in mm (got {args.size})")
    if args.focal_px is not None and not (args.focal_px > 0 and math.isfinite(args.focal_px)):
        raise BadInputError("--focal-px", f"must be > 0 (got {args.focal_px})")
    if args.fov is not None and not 1 <= args.fov <= 170:
        raise BadInputError("--fov", f"must be within 1..170 degrees (got {args.fov})")
    if args.min_confidence is not None and not 0 <= args.min_confidence <= 1:
        raise BadInputError("--min-confidence", f"must be a confidence within 0..1 (got {args.min_confidence})")


def _run_options(args: argparse.Namespace):
    """The checked camera, size and confidence options of `run` and `batch`, as one
    :class:`~autosweep_cad.pipeline.batch.RunOptions`."""
    from autosweep_cad.pipeline.batch import RunOptions

    _check_run_options(args)
    return RunOptions(focal_px=args.focal_px, fov_deg=args.fov, size_mm=args.size, min_confidence=args.min_confidence)


def cmd_run(args: argparse.Namespace) -> int:
    from autosweep_cad.pipeline.run import run_photo, run_with_masks

    options = _run_options(args).as_kwargs()
    print_options = None
    if args.to_print:
        from autosweep_cad.solids.printing import PrintOptions

        print_options = PrintOptions(shell_mm=args.shell).check()
    elif args.shell is not None:
        raise BadInputError("--shell", "needs --print")
    box = None
    if args.box is not None:
        from recognition.masks import Box

        box = Box.parse(args.box, where="--box")
    if args.masks is None:
        report = run_photo(
            args.photo,
            args.out,
            refine=args.refine,
            objectness=args.objectness,
            print_options=print_options,
            overlap_imports=True,
            box=box,
            **options,
        )
    else:
        report = run_with_masks(
            args.photo, args.masks, args.out, print_options=print_options, box=box, overlap_imports=True, **options
        )
    for w in report.warnings:
        print(f"warning: {w}", file=sys.stderr)
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in report.seconds.items())
    _say(
        args,
        f"{len(report.graph.parts)} part(s) from {args.photo}{'' if box is None else f' in box {box}'} -> {args.out} (confidence {report.graph.confidence:.2f}; "
        f"focal {report.focal_px:.0f} px, {report.focal_from}; {stages})",
    )
    return ExitCode.OK


def cmd_eval(args: argparse.Namespace) -> int:
    from autosweep_cad.pipeline.evaluate import EvalConfig, evaluate

    report = evaluate(
        args.set_dir,
        args.out,
        EvalConfig(known_camera=args.known_camera, masks=args.masks, limit=args.limit, refine=args.refine),
        progress=not args.quiet,
    )
    s = report["summary"]["all"]
    _say(
        args,
        f"{s['modeled']}/{s['scenes']} scene(s) modeled, silhouette IoU {s.get('iou_mean', float('nan')):.3f} -> {args.out}/report.md",
    )
    return ExitCode.OK


def cmd_synth(args: argparse.Namespace) -> int:
    # The image side is imported only by the commands that use it.
    from recognition.synth.engine import SynthConfig, generate

    cfg = SynthConfig(
        count=args.count,
        seed=args.seed,
        size=args.size,
        families=args.families,
        supersample=args.supersample,
        clutter=args.clutter,
        busy=args.busy,
        style=args.style,
        photos=str(args.photos),
        workers=args.workers,
    ).check()
    t0 = time.perf_counter()
    summaries = generate(cfg, args.out, progress=not args.quiet)
    dt = time.perf_counter() - t0
    _say(args, f"{len(summaries)} scene(s) in {args.out} ({dt:.1f} s, {len(summaries) / max(dt, 1e-9):.1f} scenes/s)")
    return ExitCode.OK


def cmd_train(args: argparse.Namespace) -> int:
    from recognition.training.job import load_config
    from recognition.training.loop import train

    cfg = load_config(args.config, out=args.out, steps=args.steps, seed=args.seed)
    command = "autosweep train " + " ".join(sys.argv[2:] if sys.argv[1:2] == ["train"] else sys.argv[1:])
    metrics = train(cfg, progress=not args.quiet, command=command.strip())
    _say(
        args,
        f"trained {cfg.task} for {cfg.steps} steps -> {cfg.out}/{cfg.task}.pt; "
        + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items() if k.endswith("mean") or k == "accuracy"),
    )
    return ExitCode.OK


def cmd_batch(args: argparse.Namespace) -> int:
    from autosweep_cad.pipeline.batch import run_batch

    options = _run_options(args)
    result = run_batch(
        args.inputs,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        masks_root=args.masks_root,
        resume=args.resume,
        options=options,
        progress=not args.quiet,
        debug=args.debug,
    )
    failed = result.failed
    done = len(result.records) - len(failed)
    _say(
        args,
        f"{done}/{len(result.records)} photo(s) ok ({result.skipped} already done) in {result.seconds:.1f} s -> {args.out}/batch.jsonl",
    )
    for r in failed[:20]:
        print(f"failed: {r['input']}: {r['status']}: {r['message']}", file=sys.stderr)
    if len(failed) > 20:
        print(f"failed: ... and {len(failed) - 20} more (see {args.out}/batch.jsonl)", file=sys.stderr)
    return ExitCode.OK if not failed else ExitCode.INTERNAL


def _add_studio(sub) -> None:
    p = sub.add_parser(
        "studio",
        help="check and correct a photo's model in the browser, then save it as `run` does",
        description="Model PHOTO (as `autosweep run`, or from --masks), then serve a local page that shows the "
        "photo with its masks, the model's outline and the model in 3D, and corrects it: delete a part or a mask, "
        "change a mask's class, box a missed part, set a real dimension, undo and redo. Save writes OUT as "
        "`autosweep run` does, with the photo's copy and studio.json; `autosweep studio OUT` reopens it. "
        "The page is served on 127.0.0.1 with a token in the URL it prints; Ctrl+C stops it.",
        epilog="examples:\n  autosweep studio samples/mug.jpg -o out/mug\n  autosweep studio out/mug\n"
        "  autosweep studio photo.jpg --masks photo_masks/ -o out/photo --no-browser --port 8765\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("target", type=Path, metavar="PHOTO|OUT", help="a photo, or a folder a studio saved")
    p.add_argument(
        "-o", "--out", type=Path, default=None, metavar="OUT", help="where Save writes (default: out/<photo name>)"
    )
    p.add_argument(
        "--masks", type=Path, default=None, metavar="DIR", help="start from these masks (as run --masks) instead"
    )
    p.add_argument(
        "--size", type=float, default=100.0, metavar="MM", help="largest dimension of the model in mm (default 100)"
    )
    p.add_argument("--port", type=int, default=0, metavar="N", help="port to listen on (default: a free one)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        metavar="H",
        help="address to listen on (default 127.0.0.1: this machine only; anything else lets the network in, "
        "with the token)",
    )
    p.add_argument("--no-browser", action="store_true", help="print the page's URL but open no browser")
    _common(p)
    p.set_defaults(func=cmd_studio)


def _studio_session(args: argparse.Namespace):
    """The session `studio` serves: a saved folder reopened, or a photo modeled."""
    import math

    from autosweep_cad.pipeline.studio.session import Session

    if not (0 < args.size < 1e5 and math.isfinite(args.size)):
        raise BadInputError("--size", f"must be a positive length in mm (got {args.size})")
    if not 0 <= args.port <= 65535:
        raise BadInputError("--port", f"must be 0..65535 (got {args.port})")
    target = args.target
    if target.is_dir():
        if args.masks is not None or args.out is not None:
            raise BadInputError(str(target), "is a saved folder, reopened as it is: --masks and -o go with a PHOTO")
        _say(args, f"reopening {target} ...")
        return Session.reopen(target)
    if not target.is_file():
        raise BadInputError(str(target), "no such photo or saved folder")
    out = args.out if args.out is not None else Path("out") / target.stem
    _say(args, f"modeling {target} ({'masks ' + str(args.masks) if args.masks else 'the network finds the parts'}) ...")
    return Session.open_photo(target, out, masks=args.masks, size_mm=args.size)


def cmd_studio(args: argparse.Namespace) -> int:
    import signal
    import webbrowser

    session = _studio_session(args)
    try:
        from autosweep_cad.pipeline.studio.server import start

        running = start(session, host=args.host, port=args.port)

        def stop(signum, frame):
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, stop)
        try:
            # Printed even with --quiet: the URL (and its token) is how the page is opened.
            print(f"studio: {running.url}", flush=True)
            _say(args, f"saving to {session.out}; Ctrl+C stops the studio")
            if args.host not in ("127.0.0.1", "localhost", "::1"):
                print(f"warning: listening on {args.host}: anyone with the URL can reach the studio", file=sys.stderr)
            if not args.no_browser:
                webbrowser.open(running.url)
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            _say(args, "studio stopped")
        finally:
            running.stop()
    finally:
        session.close()
    return ExitCode.OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return ExitCode.BAD_INPUT
    try:
        return int(args.func(args))
    except AutosweepError as err:
        if args.debug:
            import traceback

            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return int(err.exit_code)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # a bug: say so in one line, traceback only with --debug
        if args.debug:
            import traceback

            traceback.print_exc()
        print(
            f"error: internal error: {type(err).__name__}: {err} (run with --debug for the traceback)", file=sys.stderr
        )
        return int(ExitCode.INTERNAL)
