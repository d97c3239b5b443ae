"""``autosweep batch``: many photos through ``autosweep run`` on a Dask cluster, resumable.

This is a driver over :mod:`autosweep_cad.pipeline.run`; it adds no modeling of its own.

Inputs
    Each INPUT is a photo (JPEG, PNG, WebP, TIFF, BMP), a text file listing photos (``.txt``,
    ``.lst`` or ``.list``: one path a line, relative to the list's folder; blank lines and
    lines starting with ``#`` are skipped), or a folder. A folder that holds ``image.*`` and
    ``masks/`` is one *scene* (the layout ``autosweep synth`` writes); any other folder
    stands for its photos and its scene sub-folders (so an ``autosweep synth`` set is one
    INPUT). Folders are not searched deeper than that.

Boxes
    A list's line may end with a box, ``photos/a.jpg 10,20,200,300``: as ``autosweep run
    --box``, only the object inside it is modeled. The last word of a line is its box when
    it holds a comma and no path separator and its suffix names no photo or list, unless
    the whole line names a file that exists (so paths with spaces keep working). A box
    that is not four integers, is inverted or is under 8 px a side refuses the batch,
    naming the list's line; one that reaches outside its photo fails that photo alone. A
    photo listed with two boxes is two photos (``mug``, ``mug-2``); a box after a folder
    holds for each of its photos.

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
    ``parts``, and ``out``, ``masks``, ``box`` (``[x0, y0, x1, y1]`` or null),
    ``attempts``, ``rss_mb`` (the worker's peak resident memory after the photo) and
    ``worker`` (its process id).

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
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from enum import Enum
from pathlib import Path
from typing import Any

from autosweep_cad.errors import AutosweepError, BadInputError, NothingFoundError
from autosweep_cad.staging import check_output_dir, write_text_atomic
from recognition.masks import Box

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
    box: Box | None = None  #: the list's box for this photo (``autosweep run --box``)


def _box_list(box: Box | None) -> list[int] | None:
    """A box as a report line holds it."""
    return None if box is None else [box.x0, box.y0, box.x1, box.y1]


def _key(photo: str, box: object) -> tuple[str, tuple]:
    """A photo and its box (a report line's ``[x0, y0, x1, y1]`` or None): what a photo is
    to the batch, since one photo may be listed with several boxes."""
    return photo, tuple(box) if isinstance(box, list) else ()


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


def _listed_box(line: str, folder: Path, where: str) -> tuple[Path, Box | None]:
    """A list line's path and the box it ends with, if any (see the module docstring).

    A path may hold spaces (``photos/x y.png``), so the box is only a last word that no
    photo's name could be: it holds a comma and no path separator, and its suffix names
    no photo or list; a line naming an existing file keeps every word as its path."""
    words = line.rsplit(None, 1)
    whole = Path(line) if Path(line).is_absolute() else folder / line
    if len(words) < 2 or whole.exists():
        return whole, None
    head, last = words
    suffix = Path(last).suffix.lower()
    if "," not in last or "/" in last or "\\" in last or suffix in PHOTO_SUFFIXES | LIST_SUFFIXES:
        return whole, None
    p = Path(head)
    return (p if p.is_absolute() else folder / p), Box.parse(last, where=f"{where} box")


def _read_list(path: Path) -> list[tuple[Path, Box | None]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(str(path), f"cannot read the list of photos ({err})") from err
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(_listed_box(line, path.parent, f"{path}:{n}:"))
    return out


def _expand(item: Path, *, listed: bool, box: Box | None = None) -> list[tuple[Path, Box | None]]:
    """An INPUT (or a list's line, ``listed``) as its photos, each with its box."""
    if item.is_dir():
        scene = _scene_photo(item)
        if scene is not None:
            return [(scene, box)]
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
        return [(p, box) for p in found]
    if not listed and not item.exists():
        raise BadInputError(str(item), "no such file or folder")
    if item.suffix.lower() in LIST_SUFFIXES and item.is_file() and not listed:
        photos: list[tuple[Path, Box | None]] = []
        for p, listed_box in _read_list(item):
            photos.extend(_expand(p, listed=True, box=listed_box))
        return photos
    return [(item, box)]  # a missing listed photo is reported on its own line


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


def find_photos(
    inputs: Sequence[Path], masks_root: Path | None = None
) -> list[tuple[Path, Path | None, str | None, Box | None]]:
    """Expand INPUTs into (photo, masks or None, why masks are missing or None, its list's
    box or None), in order, each photo and box once. Raises BadInputError for an INPUT that
    does not exist or holds nothing, and for a listed box that is malformed."""
    if masks_root is not None and not Path(masks_root).is_dir():
        raise BadInputError(str(masks_root), "--masks-root must be a folder")
    seen: set[tuple[Path, Box | None]] = set()
    out = []
    for item in inputs:
        for photo, box in _expand(Path(item), listed=False):
            photo = photo.absolute()
            key = Path(os.path.normpath(photo))
            if (key, box) in seen:
                continue
            seen.add((key, box))
            masks, why = _masks_for(key, None if masks_root is None else Path(masks_root).absolute())
            out.append((key, masks, why, box))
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
    photos: list[tuple[Path, Path | None, str | None, Box | None]], out: Path, *, resume: bool
) -> tuple[list[PhotoJob], list[dict[str, Any]]]:
    """Give every photo its folder under ``out``; returns (jobs to run, records of photos
    already complete). With ``resume`` a photo whose folder has a completion marker is
    complete; its folder keeps its name, and no other photo takes a folder with a marker."""
    done: dict[tuple[str, tuple], tuple[str, dict[str, Any]]] = {}
    taken: set[str] = {REPORT.casefold(), LOCK.casefold()}
    if out.is_dir():
        for d in out.iterdir():
            if d.is_symlink() or not d.is_dir():
                taken.add(d.name.casefold())  # never write through a link or over a file
            elif (rec := _read_marker(d)) is not None:
                taken.add(d.name.casefold())
                done.setdefault(_key(rec["input"], rec.get("box")), (d.name, rec))
    jobs, complete = [], []
    for photo, masks, why, box in photos:
        job = PhotoJob(str(photo), None if masks is None else str(masks), "", why, box)
        if resume and (key := _key(job.photo, _box_list(box))) in done:
            complete.append(done[key][1])
            continue
        base = safe_name(_photo_name(photo))
        name, k = base, 1
        while name.casefold() in taken:
            k += 1
            name = f"{base}-{k}"
        taken.add(name.casefold())
        if (out / name).resolve().parent != out.resolve():  # safe_name makes this impossible
            raise BadInputError(str(photo), f"output folder '{name}' would lie outside {out}")
        jobs.append(replace(job, name=name))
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
    record: dict[str, Any] = {
        "input": job.photo,
        "masks": job.masks,
        "box": _box_list(job.box),
        "out": job.name,
        "attempts": attempt,
    }
    try:
        if job.missing_masks:
            raise BadInputError("", job.missing_masks)
        if job.masks is not None:
            from autosweep_cad.pipeline.run import run_with_masks

            result = run_with_masks(Path(job.photo), Path(job.masks), folder, box=job.box, **options.as_kwargs())
        else:
            try:
                from autosweep_cad.pipeline.run import run_photo  # the fully automatic run, once recognition exists
            except ImportError as err:
                raise BadInputError("", NO_RECOGNITION) from err
            result = run_photo(Path(job.photo), folder, box=job.box, **options.as_kwargs())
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


def _dask() -> Any:
    try:
        import dask

        # Its configuration defaults, before any dask.config.set: a set() that adds the
        # first "distributed" keys would take them all away when it is undone.
        import distributed  # noqa: F401
    except ImportError as err:
        raise AutosweepError("batch", "needs Dask: pip install 'autosweep-cad[batch]'") from err
    return dask


def _local_cluster(workers: int, debug: bool) -> tuple[Any, Any]:
    """A local cluster of warm single-threaded workers, and its client."""
    from distributed import Client, LocalCluster

    from autosweep_cad.pipeline.warm import WarmWorker

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # no fixed port to collide on, and no dashboard
        scheduler_kwargs={"dashboard": False},
        silence_logs=logging.DEBUG if debug else logging.ERROR,
        # Each worker (and a nanny's replacement) warms up before it registers, so no
        # photo waits for the CAD kernel's import (autosweep_cad.pipeline.warm).
        plugins=(WarmWorker(),),
    )
    try:
        return cluster, Client(cluster)
    except BaseException:
        cluster.close()
        raise


def _remote_client(scheduler: str) -> Any:
    from distributed import Client

    from autosweep_cad.pipeline.warm import WarmWorker

    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as err:
        raise BadInputError("--scheduler", f"cannot reach {scheduler} ({type(err).__name__}: {err})") from err
    client.register_plugin(WarmWorker())  # on its workers now, and on any that join later
    return client


@contextmanager
def _client(workers: int, scheduler: str | None, debug: bool, *, early: bool) -> Iterator[Callable[[], Any]]:
    """A function that returns the batch's Dask client, starting or waiting for it.

    With ``early``, a local cluster starts at once in a thread, so that its workers
    start and warm up while the caller lists and plans the inputs; otherwise (and for an
    existing cluster, ``scheduler``) on the first call. Closed on exit."""
    from concurrent.futures import Future, ThreadPoolExecutor

    dask = _dask()
    if not debug:
        logging.getLogger("distributed").setLevel(logging.ERROR)
    # Worker deaths are retried by the driver (once), so the scheduler gives up at the
    # first; one task per worker keeps a death from blaming a photo that was only queued.
    local = {"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}
    with dask.config.set(local if scheduler is None else {}), ThreadPoolExecutor(1) as pool:
        started: list[Future] = []

        def start() -> tuple[Any, Any]:
            if scheduler is not None:
                return None, _remote_client(scheduler)
            return _local_cluster(workers, debug)

        def get() -> Any:
            if not started:
                started.append(pool.submit(start))
            return started[0].result()[1]

        if early and scheduler is None:
            started.append(pool.submit(start))
        try:
            yield get
        finally:
            if started and started[0].exception() is None:  # waits for a start under way
                cluster, client = started[0].result()
                client.close()
                if cluster is not None:
                    cluster.close()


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
    # A local cluster starts while the inputs are listed, unless an error is already sure
    # (a missing INPUT or --masks-root, an OUT holding a batch): that one comes at once.
    early = (
        all(Path(i).exists() for i in inputs)
        and (masks_root is None or Path(masks_root).is_dir())
        and (resume or not (out / REPORT).exists())
    )
    with _client(workers, scheduler, debug, early=early) as client:
        return _run_batch(
            inputs, out, client, masks_root=masks_root, resume=resume, options=options, t0=t0, progress=progress
        )


def _run_batch(
    inputs: Sequence[Path],
    out: Path,
    client: Callable[[], Any],
    *,
    masks_root: Path | None,
    resume: bool,
    options: RunOptions,
    t0: float,
    progress: bool,
) -> BatchResult:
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
            done, n_workers = _run_jobs(jobs, out, options, client, progress=progress, already=len(complete))
            records += done
        _remove_stale_stages(out, names)
    order = {_key(str(p), _box_list(b)): i for i, (p, _, _, b) in enumerate(photos)}
    records.sort(key=lambda r: order.get(_key(r["input"], r.get("box")), len(order)))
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
        "box": _box_list(job.box),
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
    get_client: Callable[[], Any],
    *,
    progress: bool,
    already: int,
) -> tuple[list[dict[str, Any]], int]:
    from distributed import as_completed
    from tqdm import tqdm

    from autosweep_cad.pipeline.warm import WarmWorker

    records: list[dict[str, Any]] = []
    failed = 0
    client = get_client()
    if any(j.masks is None and not j.missing_masks for j in jobs):
        # Photos without masks: every worker loads the networks too, before the first photo.
        client.register_plugin(WarmWorker(recognition=True))
    with open(out / REPORT, "a", encoding="utf-8") as report:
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
