"""``autosweep batch``: many photos through ``autosweep run`` on a Dask cluster, resumable.

This is a driver over :mod:`autosweep_cad.pipeline.run`; it adds no modeling of its own.

Inputs
    Each INPUT is a photo (JPEG, PNG, WebP, TIFF, BMP), a text file listing photos (``.txt``,
    ``.lst`` or ``.list``: one path a line, relative to the list's folder; blank lines and
    lines starting with ``#`` are skipped), or a folder. A folder that holds ``image.*`` and
    ``masks/`` is one *scene* (the layout ``autosweep synth`` writes); any other folder
    stands for its photos and its scene sub-folders (so an ``autosweep synth`` set is one
    INPUT). Folders are not searched deeper than that.

Names and masks
    A photo's *name* is its file stem, or its folder's name when the stem is ``image``
    (the scene layout). The masks of a photo are, in this order: with ``--masks-root DIR``,
    ``DIR/<name>/masks/``, ``DIR/<name>/`` or ``DIR/<name>.json`` (COCO), the first that
    exists, so an ``autosweep synth`` set works as DIR; without it, ``masks/`` beside a
    photo named ``image.*``. A photo with neither goes to the fully automatic
    ``autosweep_cad.pipeline.run.run_photo`` when that exists.

Outputs
    ``OUT/<name>/`` holds what ``autosweep run`` writes; names are made safe (letters,
    digits, ``._-``, no leading dot) and unique (``mug``, ``mug-2``, ...), so no file name
    reaches outside OUT. ``OUT/<name>/.autosweep-done.json`` is the completion marker:
    the photo's report line, written last, after every output is in place.
    ``OUT/batch.jsonl`` gets one JSON line per photo as it finishes: ``input``,
    ``status`` (``ok``, ``no_part``, ``error``), ``message`` (one line), ``seconds``,
    ``parts``, and ``out``, ``masks``, ``attempts``, ``rss_mb`` (the worker's peak
    resident memory after the photo) and ``worker`` (its process id).

Failures
    A bad photo is reported and the others go on. A worker that dies is replaced (Dask's
    nanny) and its photo is tried once more, then reported as an error. ``--resume``
    keeps the photos that have a completion marker and runs the rest again; without it,
    an OUT that already holds a batch is refused.

Cluster
    By default a local cluster of N single-threaded worker processes; with ``scheduler``
    an existing ``dask.distributed`` cluster, whose workers must see the inputs and OUT
    at the same paths (a shared file system) and have this package installed. There the
    scheduler's own ``distributed.scheduler.allowed-failures`` also applies.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from autosweep_cad.errors import AutosweepError, BadInputError, NothingFoundError
from autosweep_cad.staging import check_output_dir, write_text_atomic

__all__ = [
    "DONE",
    "REPORT",
    "BatchResult",
    "PhotoJob",
    "RunOptions",
    "Status",
    "find_photos",
    "plan_jobs",
    "process_photo",
    "run_batch",
]

REPORT = "batch.jsonl"
DONE = ".autosweep-done.json"
LOCK = ".autosweep-batch.lock"
PHOTO_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff", ".bmp"})
LIST_SUFFIXES = frozenset({".txt", ".lst", ".list"})
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_MAX_NAME = 80
NO_RECOGNITION = "no masks given and recognition is not available"
#: Seconds to wait for an existing scheduler (--scheduler) to answer.
CONNECT_TIMEOUT_S = 15.0


class Status(str, Enum):
    OK = "ok"
    NO_PART = "no_part"
    ERROR = "error"


@dataclass(frozen=True)
class RunOptions:
    """What ``autosweep run`` takes besides the files, the same for every photo."""

    focal_px: float | None = None
    fov_deg: float | None = None
    size_mm: float = 100.0
    min_confidence: float | None = None

    def as_kwargs(self) -> dict[str, Any]:
        """The same-named keyword arguments of ``run_photo`` and ``run_with_masks``."""
        return asdict(self)


@dataclass(frozen=True)
class PhotoJob:
    """One photo to run: absolute paths, and the folder name under OUT."""

    photo: str
    masks: str | None
    name: str
    missing_masks: str | None = None  #: set when --masks-root has nothing for this photo


@dataclass(frozen=True)
class BatchResult:
    """Every photo's report line (skipped ones included) and the run's totals."""

    records: list[dict[str, Any]]
    skipped: int
    seconds: float
    workers: int = 0  #: workers the cluster had when the batch started (0: nothing to run)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["status"] != Status.OK.value]


# --------------------------------------------------------------------------- inputs


def _photo_name(photo: Path) -> str:
    stem = photo.stem if photo.stem.lower() != "image" else photo.parent.name
    return stem


def _scene_photo(folder: Path) -> Path | None:
    """The ``image.*`` of a scene folder (one with ``masks/``), else None."""
    if not (folder / "masks").is_dir():
        return None
    for p in sorted(folder.iterdir()):
        if p.stem.lower() == "image" and p.suffix.lower() in PHOTO_SUFFIXES and p.is_file():
            return p
    return None


def _read_list(path: Path) -> list[Path]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(str(path), f"cannot read the list of photos ({err})") from err
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            p = Path(line)
            out.append(p if p.is_absolute() else path.parent / p)
    return out


def _expand(item: Path, *, listed: bool) -> list[Path]:
    if item.is_dir():
        scene = _scene_photo(item)
        if scene is not None:
            return [scene]
        found = []
        for p in sorted(item.iterdir()):
            if p.name.startswith("."):
                continue
            if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES:
                found.append(p)
            elif p.is_dir() and (s := _scene_photo(p)) is not None:
                found.append(s)
        if not found and not listed:
            raise BadInputError(str(item), "holds no photos (JPEG, PNG, WebP, TIFF, BMP) and no scene folders")
        return found
    if not listed and not item.exists():
        raise BadInputError(str(item), "no such file or folder")
    if item.suffix.lower() in LIST_SUFFIXES and item.is_file() and not listed:
        photos: list[Path] = []
        for p in _read_list(item):
            photos.extend(_expand(p, listed=True))
        return photos
    return [item]  # a missing listed photo is reported on its own line


def _masks_for(photo: Path, masks_root: Path | None) -> tuple[Path | None, str | None]:
    name = _photo_name(photo)
    if masks_root is not None:
        if not name.strip("."):  # "." or "..": would look outside DIR
            return None, f"no masks for '{photo.name}': its name cannot name a folder in {masks_root}"
        for cand in (masks_root / name / "masks", masks_root / name, masks_root / f"{name}.json"):
            if cand.exists():
                return cand, None
        return None, f"no masks for '{name}' in {masks_root} (looked for {name}/masks/, {name}/ and {name}.json)"
    if photo.stem.lower() == "image" and (photo.parent / "masks").is_dir():
        return photo.parent / "masks", None
    return None, None


def find_photos(inputs: Sequence[Path], masks_root: Path | None = None) -> list[tuple[Path, Path | None, str | None]]:
    """Expand INPUTs into (photo, masks or None, why masks are missing or None), in order,
    each photo once. Raises BadInputError for an INPUT that does not exist or holds nothing."""
    if masks_root is not None and not Path(masks_root).is_dir():
        raise BadInputError(str(masks_root), "--masks-root must be a folder")
    seen: set[Path] = set()
    out = []
    for item in inputs:
        for photo in _expand(Path(item), listed=False):
            photo = photo.absolute()
            key = Path(os.path.normpath(photo))
            if key in seen:
                continue
            seen.add(key)
            masks, why = _masks_for(key, None if masks_root is None else Path(masks_root).absolute())
            out.append((key, masks, why))
    if not out:
        raise BadInputError(", ".join(map(str, inputs)) or "INPUT", "no photos found")
    return out


def safe_name(text: str) -> str:
    """A folder name that stays inside OUT: letters, digits and ``._-``, no leading dot."""
    name = _UNSAFE.sub("_", text).lstrip(".")[:_MAX_NAME].strip("_") or "photo"
    return name


def _read_marker(folder: Path) -> dict[str, Any] | None:
    try:
        rec = json.loads((folder / DONE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("input"), str) else None


def plan_jobs(
    photos: list[tuple[Path, Path | None, str | None]], out: Path, *, resume: bool
) -> tuple[list[PhotoJob], list[dict[str, Any]]]:
    """Give every photo its folder under ``out``; returns (jobs to run, records of photos
    already complete). With ``resume`` a photo whose folder has a completion marker is
    complete; its folder keeps its name, and no other photo takes a folder with a marker."""
    done: dict[str, tuple[str, dict[str, Any]]] = {}
    taken: set[str] = {REPORT.casefold(), LOCK.casefold()}
    if out.is_dir():
        for d in out.iterdir():
            if d.is_symlink() or not d.is_dir():
                taken.add(d.name.casefold())  # never write through a link or over a file
            elif (rec := _read_marker(d)) is not None:
                taken.add(d.name.casefold())
                done.setdefault(rec["input"], (d.name, rec))
    jobs, complete = [], []
    for photo, masks, why in photos:
        if resume and str(photo) in done:
            complete.append(done[str(photo)][1])
            continue
        base = safe_name(_photo_name(photo))
        name, k = base, 1
        while name.casefold() in taken:
            k += 1
            name = f"{base}-{k}"
        taken.add(name.casefold())
        if (out / name).resolve().parent != out.resolve():  # safe_name makes this impossible
            raise BadInputError(str(photo), f"output folder '{name}' would lie outside {out}")
        jobs.append(PhotoJob(str(photo), None if masks is None else str(masks), name, why))
    return jobs, complete


# --------------------------------------------------------------------------- one photo


def _peak_rss_mb() -> float:
    import resource

    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(kb / (1024 * 1024) if sys.platform == "darwin" else kb / 1024, 1)


def process_photo(job: PhotoJob, out: str, options: RunOptions, attempt: int = 1) -> dict[str, Any]:
    """Run one photo into ``out/<job.name>/`` (on a worker); never raises for a bad photo.

    Returns the photo's report line. On success the completion marker, holding that
    same line, is written into the folder after every other file.
    """
    t0 = time.perf_counter()
    folder = Path(out) / job.name
    record: dict[str, Any] = {"input": job.photo, "masks": job.masks, "out": job.name, "attempts": attempt}
    try:
        if job.missing_masks:
            raise BadInputError("", job.missing_masks)
        if job.masks is not None:
            from autosweep_cad.pipeline.run import run_with_masks

            result = run_with_masks(Path(job.photo), Path(job.masks), folder, **options.as_kwargs())
        else:
            try:
                from autosweep_cad.pipeline.run import run_photo  # the fully automatic run, once recognition exists
            except ImportError as err:
                raise BadInputError("", NO_RECOGNITION) from err
            result = run_photo(Path(job.photo), folder, **options.as_kwargs())
        parts = len(result.graph.parts)
        focal = f"focal {result.focal_px:.0f} px {result.focal_from}"
        warns = list(result.warnings)
        conf = result.graph.confidence
        record.update(
            status=Status.OK.value,
            message=f"{parts} part(s), confidence {conf:.2f}, {focal}"
            + (f", {len(warns)} warning(s)" if warns else ""),
            parts=parts,
            confidence=conf,
            warnings=warns,
        )
    except NothingFoundError as err:
        record.update(status=Status.NO_PART.value, message=str(err), parts=0)
    except AutosweepError as err:
        record.update(status=Status.ERROR.value, message=str(err), parts=0)
    except MemoryError:
        record.update(status=Status.ERROR.value, message="internal error: out of memory", parts=0)
    except Exception as err:  # a bug on one photo must not stop the batch: report it
        record.update(
            status=Status.ERROR.value, message=f"internal error: {type(err).__name__}: {err}".splitlines()[0], parts=0
        )
    record["seconds"] = round(time.perf_counter() - t0, 3)
    record["rss_mb"] = _peak_rss_mb()
    record["worker"] = os.getpid()
    if record["status"] == Status.OK.value:
        write_text_atomic(folder / DONE, json.dumps(record) + "\n")
    else:
        record["out"] = None
    return record


# --------------------------------------------------------------------------- the driver


@contextmanager
def _locked(out: Path) -> Iterator[None]:
    import fcntl

    fh = open(out / LOCK, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            raise BadInputError(str(out), "another batch is writing into this folder") from err
        yield
    finally:
        fh.close()


def _remove_stale_stages(out: Path, names: set[str]) -> None:
    """Staging folders left by a worker that died while writing (``staged_dir`` names)."""
    for d in out.glob(".*.autosweep-*"):
        if d.is_dir() and not d.is_symlink() and d.name[1:].split(".autosweep-")[0] in names:
            shutil.rmtree(d, ignore_errors=True)


@contextmanager
def _client(workers: int, scheduler: str | None, debug: bool) -> Iterator[Any]:
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise AutosweepError("batch", "needs Dask: pip install 'autosweep-cad[batch]'") from err
    if not debug:
        logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as err:
            raise BadInputError("--scheduler", f"cannot reach {scheduler} ({type(err).__name__}: {err})") from err
        with client:
            yield client
        return
    # Worker deaths are retried by the driver (once), so the scheduler gives up at the
    # first; one task per worker keeps a death from blaming a photo that was only queued.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}):
        with (
            LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # no fixed port to collide on, and no dashboard
                scheduler_kwargs={"dashboard": False},
                silence_logs=logging.DEBUG if debug else logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client


def _worker_died(err: BaseException) -> bool:
    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    return isinstance(err, (KilledWorker, CommClosedError))


def run_batch(
    inputs: Sequence[Path],
    out: Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    masks_root: Path | None = None,
    resume: bool = False,
    options: RunOptions = RunOptions(),
    progress: bool = True,
    debug: bool = False,
) -> BatchResult:
    """Run every photo of ``inputs`` into ``out`` (see the module docstring)."""
    if scheduler is None and not 1 <= workers <= 256:
        raise BadInputError("--workers", f"must be 1..256 (got {workers})")
    t0 = time.perf_counter()
    out = check_output_dir(Path(out)).absolute()
    photos = find_photos(inputs, masks_root)
    if not resume and (out / REPORT).exists():
        raise BadInputError(
            str(out), f"holds a batch already ({REPORT}): add --resume to finish it, or choose another folder"
        )
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        jobs, complete = plan_jobs(photos, out, resume=resume)
        names = {j.name for j in jobs}
        _remove_stale_stages(out, names)
        # The report starts with the photos already complete; the rest are appended as
        # they finish, so an interrupted batch keeps every line it had.
        write_text_atomic(out / REPORT, "".join(json.dumps(r) + "\n" for r in complete))
        records = list(complete)
        n_workers = 0
        if jobs:
            done, n_workers = _run_jobs(
                jobs,
                out,
                options,
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                debug=debug,
                already=len(complete),
            )
            records += done
        _remove_stale_stages(out, names)
    order = {str(p): i for i, (p, _, _) in enumerate(photos)}
    records.sort(key=lambda r: order.get(r["input"], len(order)))
    return BatchResult(records=records, skipped=len(complete), seconds=time.perf_counter() - t0, workers=n_workers)


def _submit(client: Any, job: PhotoJob, i: int, out: Path, options: RunOptions, attempt: int) -> Any:
    """One photo's future on the cluster (its key names the photo and the attempt)."""
    return client.submit(
        process_photo, job, str(out), options, attempt, key=f"autosweep-photo-{i}-{attempt}-{job.name}", pure=False
    )


def _failure_record(job: PhotoJob, attempt: int, err: BaseException) -> dict[str, Any]:
    """The report line of a photo whose task failed on the cluster (not in the run)."""
    if _worker_died(err):
        why = "the worker died while running it" + (", twice" if attempt > 1 else "")
    else:
        why = f"internal error: {type(err).__name__}: {err}"
    return {
        "input": job.photo,
        "masks": job.masks,
        "out": None,
        "attempts": attempt,
        "status": Status.ERROR.value,
        "message": why.splitlines()[0],
        "parts": 0,
        "seconds": None,
        "rss_mb": None,
    }


def _run_jobs(
    jobs: list[PhotoJob],
    out: Path,
    options: RunOptions,
    *,
    workers: int,
    scheduler: str | None,
    progress: bool,
    debug: bool,
    already: int,
) -> tuple[list[dict[str, Any]], int]:
    from distributed import as_completed
    from tqdm import tqdm

    records: list[dict[str, Any]] = []
    failed = 0
    with _client(workers, scheduler, debug) as client, open(out / REPORT, "a", encoding="utf-8") as report:
        n_workers = len(client.scheduler_info().get("workers", {}))
        bar = tqdm(
            total=len(jobs) + already,
            initial=already,
            unit="photo",
            disable=not progress,
            file=sys.stderr,
            dynamic_ncols=True,
        )
        bar.set_postfix_str("0 failed")
        pending = {}
        for i, job in enumerate(jobs):
            pending[_submit(client, job, i, out, options, 1)] = (i, job, 1)
        queue = as_completed(list(pending))
        try:
            for fut in queue:
                i, job, attempt = pending.pop(fut)
                try:
                    record = fut.result()
                except Exception as err:
                    if _worker_died(err) and attempt == 1:
                        again = _submit(client, job, i, out, options, 2)
                        pending[again] = (i, job, 2)
                        queue.add(again)
                        continue
                    record = _failure_record(job, attempt, err)
                finally:
                    fut.release()
                report.write(json.dumps(record) + "\n")
                report.flush()
                os.fsync(report.fileno())
                records.append(record)
                if record["status"] != Status.OK.value:
                    failed += 1
                    bar.set_postfix_str(f"{failed} failed")
                bar.update(1)
        except BaseException:
            client.cancel(list(pending))
            raise
        finally:
            bar.close()
    return records, n_workers
