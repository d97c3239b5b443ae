"""Atomic outputs: nothing half-written is ever left where a user looks.

Single files are written to a temporary sibling and renamed into place. A command that
writes a folder of files stages them all in a temporary folder beside the target and
moves them in only after every file was written, so a failed run leaves no partial
output and never replaces an earlier good file with a broken one. Files already in the
target folder that the command does not write are left alone, except in the subfolders
named as ``whole``: those hold one set (a run's ``masks/``), which a new run's set
replaces entirely, so no stale member of an earlier set is read as part of the new one.

What lands gets the modes a plain ``mkdir`` and ``open`` would give under the current
umask (folders ``0o777 & ~umask``, files ``0o666 & ~umask``), not the private ``0o700`` /
``0o600`` of the temporary folders and files it is staged in; the modes are set before
the rename, so the output never appears with other modes.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from autosweep_cad.errors import BadInputError

__all__ = ["check_output_dir", "staged_dir", "write_bytes_atomic", "write_text_atomic"]


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


def _umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)  # no way to read it but to set it: set it back at once
    os.umask(mask)
    return mask


def _plain_modes(root: Path) -> None:
    """Give ``root`` and everything in it the modes of a plain mkdir/open (see above)."""
    mask = _umask()
    dir_mode, file_mode = 0o777 & ~mask, 0o666 & ~mask
    for path in root.rglob("*"):
        if path.is_symlink():
            continue  # chmod would follow the link
        if path.is_dir():
            os.chmod(path, dir_mode)
        elif path.is_file():
            os.chmod(path, file_mode)
    os.chmod(root, dir_mode)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0o600
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def check_output_dir(out: Path) -> Path:
    """Refuse an output path that cannot become a folder, before any work is done."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInputError(str(out), "exists and is not a directory")
    base = _existing_ancestor(out)
    if not base.is_dir():
        raise BadInputError(str(out), f"{base} is a file, so no folder can be made here")
    if not os.access(base, os.W_OK):
        raise BadInputError(str(out), f"cannot write into {base}")
    return out


@contextmanager
def staged_dir(out: Path, *, whole: tuple[str, ...] = ()) -> Iterator[Path]:
    """Yield a temporary folder; on success its files replace those in ``out`` (and each
    subfolder named in ``whole`` that the stage holds replaces that subfolder)."""
    out = check_output_dir(Path(out)).absolute()
    base = _existing_ancestor(out.parent)
    try:
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.autosweep-", dir=base))
    except OSError as err:
        raise BadInputError(str(out), f"cannot write into {base} ({err.strerror or err})") from err
    try:
        yield stage
        _plain_modes(stage)  # mkdtemp made it 0o700
        out.parent.mkdir(parents=True, exist_ok=True)
        if not out.exists():
            os.rename(stage, out)
            return
        for name in whole:
            new, old = stage / name, out / name
            if new.is_dir() and old.exists():
                # Set aside, then swapped in: a failure between leaves the old set, not none.
                trash = Path(tempfile.mkdtemp(prefix=f".{name}.old-", dir=out))
                os.rename(old, trash / name)
                try:
                    os.rename(new, old)
                except OSError:
                    os.rename(trash / name, old)
                    raise
                finally:
                    shutil.rmtree(trash, ignore_errors=True)
        for src in sorted(stage.rglob("*")):
            if src.is_dir():
                continue
            dst = out / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
