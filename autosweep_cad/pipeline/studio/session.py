"""One studio session: a photo, the versions of its model, undo and redo, Save.

A version is what ``autosweep run PHOTO --masks M --size S`` would make of the masks M
the user has reached: the same modeling stage, the same build and the same files,
written by the same function as ``run`` (:func:`autosweep_cad.pipeline.run`'s
``build_and_write``) into a private working folder, one folder per version: at once the
files the page shows, and the others (STEP, STL, 3MF, scripts, ``preview.png``) when the
version is saved or one of them is downloaded (:meth:`Session.complete`). Undo and
redo move between versions already built, so they cost nothing; Save copies the current
version's files into OUT in one atomic step (:func:`autosweep_cad.staging.staged_dir`),
with a copy of the photo and ``studio.json``, so that ``autosweep studio OUT`` reopens it.

A correction that fails (bad input, nothing found, a fit that cannot be made) raises an
:class:`~autosweep_cad.errors.AutosweepError` and leaves the session as it was: the last
good version stays current.

What is re-fitted: a new real dimension rescales the fitted parts without fitting them
again, and so does a number edit (one of ``autosweep edit``'s, applied by the edit
library to the fitted graph); a deleted, re-classed, added or brushed mask, or a profile
assigned to another body, re-fits the photo's masks (the network is not run again,
except inside a box), and of those only the bodies whose own masks changed are fitted
anew: the others' fits are kept by their inputs
(:class:`~recognition.modeling.fit_cache.FitCache`), and what joins the parts (handles,
placement by contact, coaxial stacks) is done again.

A version's graph is the graph fitted to its masks (the profiles the user assigned forced
onto their bodies) at its size, with its number edits applied in order by the edit
library's ``edit_graph``. A number edit describes a fitted part, not its masks, so a later
correction of the masks (or of a profile's body) re-fits them and drops the number edits
on the parts whose masks it changed, keeping the others (:attr:`Version.dropped` lists
the dropped ones); a new dimension keeps them all and rescales the model under them.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.files.export import Format
from autosweep_cad.staging import check_output_dir, staged_dir
from recognition.masks import Box, MaskClass, MaskSet, load_photo, read_masks
from recognition.modeling import FittedParts, ModelingResult, graph_from_fit
from recognition.modeling.fit_cache import FitCache

if TYPE_CHECKING:
    from recognition.modeling.strokes import BoxStrokes, CylinderStrokes

__all__ = ["SCHEMA", "STUDIO_FILE", "Session", "Version", "Work"]

#: The file Save writes beside the outputs of ``run``: the photo's copy, the model's
#: name and size, whether ``mask_scores.json`` belongs to these masks, and (optional, so
#: that a folder saved before them reads) the profiles assigned by hand, the number
#: edits and the stroked bodies' far ends, which reopening applies again to the masks' fit.
STUDIO_FILE = "studio.json"
SCHEMA = "autosweep.studio/1"
#: Versions kept for undo; older ones are dropped with their files.
HISTORY = 30
#: The model's files a version is written with at once: what the page shows (the 3D
#: view's GLB; parts.json, which the page's downloads and the scripts read). The others
#: cost about as much again to write and wait for Save or a download (Session.complete).
SHOWN = (Format.GLB, Format.GRAPH)
#: A new dimension: at most this many rescales to settle the tessellation's drift ...
SETTLE_STEPS = 8
#: ... after which the measure must be within this share of the length asked for (an
#: edit given in mm may hold it whatever the scale).
SETTLE_SHARE = 1e-2
#: A photo's copy in OUT is ``photo<suffix>``, the suffix of the photo opened.
_PHOTO_NAME = re.compile(r"photo(\.[a-z0-9]{1,5})?")
_MODEL_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


@dataclass(frozen=True)
class Work:
    """What the user has reached: the photo's masks, the segmenter's scores of them (None:
    all given by the user), the model's largest dimension in mm as fitted, the profiles
    assigned to a body by hand (profile mask, body mask), the number edits (as
    :func:`autosweep_cad.edit.edit_graph` takes them), in the order given, and the far
    ends of the stroked parts' axes (body mask, pixel (x, y); their lengths follow from
    them, ``fit_parts(..., ends=...)``), kept while their body masks are unchanged."""

    masks: MaskSet
    scores: dict[str, float] | None
    size_mm: float
    assign: tuple[tuple[str, str], ...] = ()
    edits: tuple[tuple[str, str], ...] = ()
    ends: tuple[tuple[str, tuple[float, float]], ...] = ()


@dataclass(frozen=True)
class Version:
    """One built model: its number, what made it, its fit and result, its files, and the
    number edits that the correction which made it dropped (it re-fitted the masks)."""

    number: int
    work: Work
    fit: FittedParts
    result: ModelingResult
    folder: Path
    note: str
    seconds: float
    dropped: tuple[tuple[str, str], ...] = ()


class Session:
    """The versions of one photo's model (see the module docstring).

    Use :meth:`open_photo` or :meth:`reopen`; :meth:`close` removes the working folder.
    """

    def __init__(self, photo: Path, photo_bytes: bytes, image: np.ndarray, out: Path, name: str) -> None:
        self.photo = Path(photo)
        self.photo_bytes = photo_bytes
        self.image = image
        self.out = Path(out)
        self.name = name
        self.workdir = Path(tempfile.mkdtemp(prefix="autosweep-studio-"))
        self._versions: list[Version] = []
        self._at = -1
        self._count = 0
        self.saved: int | None = None
        # The bodies' fits by their inputs: a correction fits again only the bodies whose
        # masks it changed (recognition.modeling.fit_cache).
        self._fits = FitCache()
        self._complete: set[int] = set()  # the versions whose folders hold every file

    # ------------------------------------------------------------------ opening
    @classmethod
    def open_photo(cls, photo: Path, out: Path, *, masks: Path | None = None, size_mm: float = 100.0) -> Session:
        """A session on ``photo``: its masks predicted by the shipped GeoNet, or read from
        ``masks`` (a folder or COCO JSON, as ``run --masks``). Nothing is written to
        ``out`` until :meth:`save`."""
        from autosweep_cad.pipeline.run import model_name, recognize

        check_output_dir(out)
        photo = Path(photo)
        image = load_photo(photo)
        session = cls(photo, photo.read_bytes(), image, out, model_name(photo))
        try:
            if masks is None:
                found, scores, fit, source, _ = recognize(photo, image, refine=True, focal_px=None, fov_deg=None)
                session._push(Work(found, scores, size_mm), "the network's masks", fit=fit, focal_from=source)
            else:
                given = read_masks(masks, shape=image.shape[:2])
                session._push(Work(given, None, size_mm), f"the masks of {masks}")
        except BaseException:
            session.close()
            raise
        return session

    @classmethod
    def reopen(cls, out: Path) -> Session:
        """A session on a folder an earlier session saved (BadInputError naming it when it
        is not one, or is damaged)."""
        out = Path(out)
        photo, name, work = read_saved(out)
        session = cls(photo, photo.read_bytes(), load_photo(photo), out, name)
        try:
            session._push_saved(_checked_against(work, session.image, out), f"reopened from {out}")
        except BaseException:
            session.close()
            raise
        session.saved = session.current.number
        return session

    def close(self) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)

    # ------------------------------------------------------------------ versions
    @property
    def current(self) -> Version:
        return self._versions[self._at]

    @property
    def numbers(self) -> tuple[int, ...]:
        """The numbers of the versions held (at most :data:`HISTORY`), oldest first."""
        return tuple(v.number for v in self._versions)

    @property
    def can_undo(self) -> bool:
        return self._at > 0

    @property
    def can_redo(self) -> bool:
        return self._at < len(self._versions) - 1

    def _fit(self, work: Work) -> tuple[FittedParts, str | None]:
        """The modeling stage's fit of ``work``'s masks, and where its focal came from."""
        from autosweep_cad.pipeline.run import fit_mask_set

        return fit_mask_set(
            self.image,
            work.masks,
            self.photo,
            focal_px=None,
            fov_deg=None,
            assign=dict(work.assign) or None,
            network=work.scores is not None,
            cache=self._fits,
            ends=dict(work.ends) or None,
        )

    def _graph(
        self, fit: FittedParts, work: Work, size_mm: float, unedited: ModelingResult | None = None
    ) -> ModelingResult:
        """The fitted parts as a graph ``size_mm`` across, ``work``'s number edits applied
        (``unedited``: that graph before the edits, where the caller has it already)."""
        from autosweep_cad.pipeline.studio.corrections import edited

        return edited(unedited or graph_from_fit(fit, size_mm=size_mm, name=self.name), work.edits)

    def _push(
        self,
        work: Work,
        note: str,
        *,
        fit: FittedParts | None = None,
        focal_from: str | None = None,
        dropped: tuple[tuple[str, str], ...] = (),
        unedited: ModelingResult | None = None,
    ) -> Version:
        """Model, build and write ``work`` into a new version made current (after the
        current one; the versions that an undo had left are dropped). ``unedited``: the
        graph of ``fit`` at ``work``'s size before its number edits, where made already."""
        from autosweep_cad.pipeline.run import build_and_write

        t0 = time.perf_counter()
        if fit is None:
            fit, focal_from = self._fit(work)
        result = self._graph(fit, work, work.size_mm, unedited)
        if focal_from is not None:
            result = replace(result, focal_from=focal_from)
        self._count += 1
        folder = self.workdir / f"v{self._count}"
        # What the page shows now (the GLB, parts.json, the overlay, the masks); the other
        # files when they are saved or downloaded (:meth:`complete`).
        result = build_and_write(
            self.image, work.masks, result, folder, scores=work.scores, seconds={}, formats=SHOWN, preview=False
        )
        version = Version(self._count, work, fit, result, folder, note, time.perf_counter() - t0, dropped)
        for gone in self._versions[self._at + 1 :]:
            shutil.rmtree(gone.folder, ignore_errors=True)
        self._versions = self._versions[: self._at + 1] + [version]
        while len(self._versions) > HISTORY:
            shutil.rmtree(self._versions.pop(0).folder, ignore_errors=True)
        self._at = len(self._versions) - 1
        return version

    def complete(self, version: Version | None = None) -> Path:
        """``version``'s (None: the current one's) folder with every file ``autosweep run``
        writes: a version is written with what the page shows only, and the rest (STEP,
        STL, 3MF, the scripts, ``preview.png``) the first time it is saved or one of them
        is asked for. Returns the folder."""
        from autosweep_cad.files.export import Format
        from autosweep_cad.pipeline.run import write_remaining

        version = self.current if version is None else version
        if version.number not in self._complete:
            rest = tuple(f for f in Format if f not in SHOWN)
            write_remaining(version.result.graph, version.folder, rest, preview=True)
            self._complete.add(version.number)
        return version.folder

    def _push_saved(self, work: Work, note: str) -> Version:
        """:meth:`_push` of what a saved folder holds; a failure names the folder."""
        try:
            return self._push(work, note)
        except BadInputError as err:
            raise BadInputError(str(self.out), f"what it holds cannot be modeled again ({err})") from err

    def _refit(
        self,
        masks: MaskSet,
        scores: dict[str, float] | None,
        note: str,
        assign: tuple[tuple[str, str], ...] | None = None,
        ends: tuple[tuple[str, tuple[float, float]], ...] | None = None,
    ) -> Version:
        """A new version from corrected masks (``assign``: the forced pairs, None: the
        current ones that still name a profile and a body; ``ends``: the stroked bodies'
        far ends, None: the current ones whose body masks are unchanged), fitted again; the number
        edits on parts whose masks the correction changed are dropped (they describe the
        fitted part, not the masks), the others applied again
        (:func:`~autosweep_cad.pipeline.studio.corrections.kept_edits`)."""
        from autosweep_cad.pipeline.studio.corrections import kept_assignments, kept_edits, kept_ends

        now = self.current
        work = now.work
        pairs = kept_assignments(masks, work.assign if assign is None else assign)
        if ends is None:
            ends = kept_ends(work.masks, masks, work.ends)
        new = replace(work, masks=masks, scores=scores, assign=pairs, edits=(), ends=ends)
        fit, focal_from = self._fit(new)
        after = graph_from_fit(fit, size_mm=work.size_mm, name=self.name)
        if work.edits:
            before = graph_from_fit(now.fit, size_mm=work.size_mm, name=self.name)
            kept, dropped = kept_edits(before, after, work.masks, masks, work.edits)
            if kept:
                try:
                    return self._push(
                        replace(new, edits=kept), note, fit=fit, focal_from=focal_from, dropped=dropped, unedited=after
                    )
                except BadInputError:
                    pass  # an edit the new fit cannot take after all (a radius now too large): drop them all
        return self._push(new, note, fit=fit, focal_from=focal_from, dropped=work.edits, unedited=after)

    def undo(self) -> Version:
        if not self.can_undo:
            raise BadInputError("undo", "nothing to undo")
        self._at -= 1
        return self.current

    def redo(self) -> Version:
        if not self.can_redo:
            raise BadInputError("redo", "nothing to redo")
        self._at += 1
        return self.current

    # ------------------------------------------------------------------ corrections
    def delete_part(self, part: str) -> Version:
        """Delete a part: the masks it was modeled from go, the rest is fitted again."""
        from autosweep_cad.pipeline.studio.corrections import without

        sources = self.current.result.sources
        if part not in sources:
            raise BadInputError(f"part {part}", "no such part in this version")
        work = self.current.work
        masks, scores = without(work.masks, work.scores, sources[part])
        return self._refit(masks, scores, f"deleted {part}")

    def delete_mask(self, mask: str) -> Version:
        """Delete one mask (a false part on the background, a wrong profile)."""
        from autosweep_cad.pipeline.studio.corrections import without

        work = self.current.work
        masks, scores = without(work.masks, work.scores, [mask])
        return self._refit(masks, scores, f"deleted mask {mask}")

    def set_class(self, mask: str, cls: MaskClass) -> Version:
        """Give a mask another class (body or profile, cylinder or cuboid)."""
        from autosweep_cad.pipeline.studio.corrections import reclassed

        work = self.current.work
        masks, scores, name = reclassed(work.masks, work.scores, mask, cls)
        return self._refit(masks, scores, f"{mask} is now {name}")

    def add_box(self, box: Box, cls: MaskClass = MaskClass.CYLINDER_BODY) -> Version:
        """A missed part inside ``box``: the segmenter's box prompt finds it, or, when
        the network finds nothing there, GrabCut does (as a ``cls`` body mask)."""
        from autosweep_cad.errors import NothingFoundError
        from autosweep_cad.pipeline.run import segmenter
        from autosweep_cad.pipeline.studio.corrections import added
        from recognition.vision.grabcut import grabcut_in_box

        h, w = self.image.shape[:2]
        box.check_inside(w, h)
        if not cls.is_body:
            raise BadInputError(f"box {box}", f"finds a body; {cls.value} is a profile class")
        work = self.current.work
        where = f"box {box}"
        try:
            seg = segmenter(True).in_box(self.image, box)
            masks, scores, names = added(work.masks, work.scores, seg.masks, seg.scores, where=where)
            how = "the network"
        except (NothingFoundError, BadInputError):
            found = grabcut_in_box(self.image, box, exclude=work.masks.union())
            grab = MaskSet(w, h, (_instance(cls, found),))
            masks, scores, names = added(work.masks, work.scores, grab, None, where=where)
            how = "GrabCut"
        return self._refit(masks, scores, f"{how} found {', '.join(names)} in box {box}")

    def add_strokes(self, strokes: CylinderStrokes | BoxStrokes) -> Version:
        """A missed part given by its 3-Sweep strokes (photo pixels): its profile and body
        masks (:func:`recognition.modeling.strokes.masks_from_strokes`, snapped to the
        photo's edges) are added, and the masks fitted again as for a boxed part. Bad
        strokes, or strokes on a part already modeled, raise BadInputError and leave the
        session as it was. The new body's length follows from where the axis stroke ends,
        snapped (:attr:`~recognition.modeling.strokes.StrokeMasks.far_end`), for as long as
        its body mask is left as the strokes gave it."""
        from autosweep_cad.pipeline.studio.corrections import kept_ends, stroked
        from recognition.modeling.strokes import masks_from_strokes

        got = masks_from_strokes(self.image, strokes)
        work = self.current.work
        masks, scores, names = stroked(work.masks, work.scores, got.body, got.profile, got.cylinder)
        ends = (*kept_ends(work.masks, masks, work.ends), (names[0], got.far_end))
        return self._refit(masks, scores, f"the strokes gave {', '.join(names)}", ends=ends)

    def paint(
        self,
        mask: str | None,
        points: Any,
        radius_px: int,
        *,
        erase: bool = False,
        cls: MaskClass | None = None,
    ) -> Version:
        """Paint (``erase``: erase) a round brush of ``radius_px`` along the polyline
        ``points`` (n, 2), photo pixels, into the mask ``mask``, or, ``mask`` None, into a
        new mask of class ``cls`` (:func:`~.corrections.brush_stroke`,
        :func:`~.corrections.brushed`: a body takes only the pixels no other body
        claims, a mask stays one region); the masks are fitted again as for any mask
        correction (the number edits are dropped). Bad input (an unknown mask, a radius
        not 1..200 px, not 1..5000 points, a point off the photo, an erasing that would
        empty the mask, a stroke that changes nothing) raises BadInputError in one
        sentence and leaves the session as it was."""
        from autosweep_cad.pipeline.studio.corrections import brush_stroke, brushed

        work = self.current.work
        stroke = brush_stroke(points, radius_px, work.masks.width, work.masks.height)
        masks, scores, name = brushed(work.masks, work.scores, mask, cls, stroke, erase=erase)
        if erase:
            note = f"erased part of {name}"
        else:
            note = f"painted {name}" if mask is not None else f"painted a new mask {name}"
        return self._refit(masks, scores, f"{note} (brush radius {radius_px} px)")

    def assign_profile(self, profile: str, body: str | None) -> Version:
        """Say which body mask ``profile`` belongs to (None: the labelling chooses again);
        the masks are fitted again with that pair forced (the number edits are dropped)."""
        from autosweep_cad.pipeline.studio.corrections import assigned

        work = self.current.work
        pairs = assigned(work.masks, work.assign, profile, body)
        note = f"{profile} belongs to {body}" if body is not None else f"{profile}'s body left to the labelling"
        return self._refit(work.masks, work.scores, note, assign=pairs)

    def set_dimension(self, part: str | None, measure: Any, mm: float) -> Version:
        """Scale the whole model so that ``part``'s (None: the model's) ``measure``
        (:class:`~.corrections.Measure`) is ``mm``; the fit is kept, only the size changes
        (the number edits are applied again at the new size)."""
        from autosweep_cad.pipeline.studio.corrections import Measure, measured, spelled

        measure = Measure(measure)
        what = f"{measure.value} of {part or 'the model'}"
        if not (isinstance(mm, (int, float)) and math.isfinite(mm) and 0 < mm < 1e5):
            raise BadInputError(what, f"must be a length in mm greater than 0 (got {mm})")
        now = self.current
        size = now.work.size_mm
        for _ in range(SETTLE_STEPS):  # the tessellation of a scaled model differs a little: settle it
            got = measured(self._graph(now.fit, now.work, size).graph, part, measure)
            if not got > 0:
                raise BadInputError(what, "is zero in this model, so no scale can make it a length")
            if abs(got - mm) <= 1e-4 * mm:
                break
            size *= mm / got
        else:
            if abs(got - mm) > SETTLE_SHARE * mm:  # an edit in mm holds it (height:body_0:120)
                edits = ", ".join(spelled(e) for e in now.work.edits) or "none"
                raise BadInputError(
                    what,
                    f"scaling the model does not make it {mm:g} mm (it reaches {got:.4g} mm): "
                    f"a number edit holds it ({edits}); undo that edit, or edit the part instead",
                )
        if not 0 < size < 1e5:
            raise BadInputError(what, f"{mm:g} mm would make the model {size:.3g} mm across")
        work = replace(now.work, size_mm=size)
        return self._push(work, f"{what} set to {mm:g} mm", fit=now.fit, focal_from=now.result.focal_from)

    def edit(self, kind: str, text: str) -> Version:
        """One number edit as ``autosweep edit`` spells it: ``kind`` ``op`` and ``text``
        ``NAME:PART[:ARGS]`` (``--op``), or ``set`` and ``PATH=VALUE`` (``--set``),
        applied by the edit library after the version's earlier edits; the fit is kept.
        A bad edit raises the library's BadInputError (or PartGraphError) and leaves the
        session as it was."""
        from autosweep_cad.pipeline.studio.corrections import checked_edit, spelled

        edit = checked_edit(kind, text)
        now = self.current
        work = replace(now.work, edits=(*now.work.edits, edit))
        return self._push(work, f"applied {spelled(edit)}", fit=now.fit, focal_from=now.result.focal_from)

    def revert(self) -> Version:
        """A new version from what OUT holds (the last Save), undoable like any other."""
        _, _, work = read_saved(self.out)
        return self._push_saved(_checked_against(work, self.image, self.out), f"reverted to {self.out}")

    # ------------------------------------------------------------------ saving
    def save(self) -> Path:
        """Write the current version into OUT as ``autosweep run`` does (atomically, the
        masks replaced as a set), with the photo's copy and :data:`STUDIO_FILE`."""
        now = self.current
        self.complete(now)
        suffix = self.photo.suffix.lower()
        photo_name = "photo" + (suffix if _PHOTO_NAME.fullmatch("photo" + suffix) else "")
        doc = {
            "schema": SCHEMA,
            "photo": photo_name,
            "name": self.name,
            "size_mm": now.work.size_mm,
            "mask_scores": now.work.scores is not None,
            "assign": dict(now.work.assign),
            "edits": [list(e) for e in now.work.edits],
            "ends": {name: list(px) for name, px in now.work.ends},
        }
        with staged_dir(self.out, whole=("masks",)) as stage:
            for src in sorted(now.folder.rglob("*")):
                if src.is_file():
                    dst = stage / src.relative_to(now.folder)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src, dst)
            (stage / photo_name).write_bytes(self.photo_bytes)
            (stage / STUDIO_FILE).write_text(json.dumps(doc, indent=1) + "\n")
        self.saved = now.number
        return self.out


def _instance(cls: MaskClass, mask: np.ndarray):
    from recognition.masks import Instance

    return Instance(cls, 0, mask, "grabcut")


def _checked_against(work: Work, image: np.ndarray, out: Path) -> Work:
    h, w = image.shape[:2]
    if (work.masks.width, work.masks.height) != (w, h):
        raise BadInputError(str(out), f"its masks are {work.masks.width}x{work.masks.height}, the photo {w}x{h}")
    return work


def read_saved(out: Path) -> tuple[Path, str, Work]:
    """What a saved folder holds: its photo's path, the model's name and the work (masks,
    scores, size). BadInputError naming the folder, in one sentence, when it is not a
    saved studio result or is damaged."""
    where = str(out)
    if not out.is_dir():
        raise BadInputError(where, "no such folder")
    doc = _studio_doc(out)
    photo = out / doc["photo"]
    if not photo.is_file():
        raise BadInputError(where, f"the photo's copy {doc['photo']} is missing")
    image = load_photo(photo)
    if not (out / "masks").is_dir():
        raise BadInputError(where, "has no masks/ folder")
    masks = read_masks(out / "masks", shape=image.shape[:2])
    scores = _saved_scores(out, masks) if doc["mask_scores"] else None
    assign, edits = _saved_corrections(out, doc, masks)
    ends = _saved_ends(out, doc, masks)
    return photo, doc["name"], Work(masks, scores, float(doc["size_mm"]), assign, edits, ends)


def _saved_corrections(
    out: Path, doc: dict, masks: MaskSet
) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    """The assigned profiles and the number edits of a :data:`STUDIO_FILE`, checked."""
    from autosweep_cad.pipeline.studio.corrections import checked_edit, kept_assignments

    where = str(out)
    assign = doc.get("assign", {})
    if not isinstance(assign, dict) or not all(isinstance(v, str) for v in assign.values()):
        raise BadInputError(where, f"{STUDIO_FILE}'s assign is not a map of profile masks to body masks")
    pairs = tuple(assign.items())
    if kept_assignments(masks, pairs) != pairs:
        raise BadInputError(where, f"{STUDIO_FILE} assigns a profile or a body that masks/ does not hold")
    edits = doc.get("edits", [])
    if not isinstance(edits, list) or not all(isinstance(e, list) and len(e) == 2 for e in edits):
        raise BadInputError(where, f"{STUDIO_FILE}'s edits are not a list of [op or set, text] pairs")
    try:
        checked = tuple(checked_edit(kind, text) for kind, text in edits)
    except BadInputError as err:
        raise BadInputError(where, f"{STUDIO_FILE} holds an edit the studio does not take ({err})") from err
    return pairs, checked


def _saved_ends(out: Path, doc: dict, masks: MaskSet) -> tuple[tuple[str, tuple[float, float]], ...]:
    """The stroked bodies' far ends of a :data:`STUDIO_FILE` (absent in a folder saved
    before them: none), checked: body masks that masks/ holds, pixels on the photo."""
    where = str(out)
    ends = doc.get("ends", {})
    bodies = {i.name for i in masks.bodies}

    def pixel(px: object) -> bool:
        return (
            isinstance(px, list)
            and len(px) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in px)
            and 0 <= px[0] <= masks.width
            and 0 <= px[1] <= masks.height
        )

    if not isinstance(ends, dict) or not all(pixel(px) for px in ends.values()):
        raise BadInputError(where, f"{STUDIO_FILE}'s ends are not a map of body masks to [x, y] pixels on the photo")
    if not set(ends) <= bodies:
        raise BadInputError(where, f"{STUDIO_FILE} gives an end to a body that masks/ does not hold")
    return tuple((name, (float(px[0]), float(px[1]))) for name, px in ends.items())


def _studio_doc(out: Path) -> dict:
    where = str(out)
    path = out / STUDIO_FILE
    if not path.is_file():
        raise BadInputError(
            where,
            f"has no {STUDIO_FILE}, so it was not saved by the studio "
            f"(open it with `autosweep studio PHOTO --masks {out}/masks -o {out}`)",
        )
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise BadInputError(where, f"{STUDIO_FILE} cannot be read ({type(err).__name__})") from err
    size = doc.get("size_mm") if isinstance(doc, dict) else None
    ok = (
        isinstance(doc, dict)
        and doc.get("schema") == SCHEMA
        and isinstance(doc.get("photo"), str)
        and _PHOTO_NAME.fullmatch(doc["photo"]) is not None
        and isinstance(doc.get("name"), str)
        and _MODEL_NAME.fullmatch(doc["name"]) is not None
        and isinstance(size, (int, float))
        and not isinstance(size, bool)
        and math.isfinite(size)
        and 0 < size < 1e5
        and isinstance(doc.get("mask_scores"), bool)
    )
    if not ok:
        raise BadInputError(where, f"{STUDIO_FILE} is not a {SCHEMA} document (schema, photo, name, size_mm)")
    return doc


def _saved_scores(out: Path, masks: MaskSet) -> dict[str, float]:
    where = str(out)
    try:
        doc = json.loads((out / "mask_scores.json").read_text())
    except (OSError, ValueError) as err:
        raise BadInputError(where, f"mask_scores.json cannot be read ({type(err).__name__})") from err
    names = {i.name for i in masks.instances}
    if not isinstance(doc, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1 for v in doc.values()
    ):
        raise BadInputError(where, "mask_scores.json is not a map of mask names to scores in 0..1")
    return {k: float(v) for k, v in doc.items() if k in names}
