"""Saving and loading network checkpoints, safely.

A checkpoint is one ``torch.save`` file holding plain data only: ``format``, the network's
``config`` dict, its ``state_dict`` and a ``provenance`` dict (the command, data and
metrics that made it). It is read with ``weights_only=True``, so a file cannot run code,
and the shipped files are checked against their SHA-256 in ``weights/SHA256SUMS``.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import TYPE_CHECKING, cast

from autosweep_cad.errors import WeightsError
from autosweep_cad.staging import write_bytes_atomic

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = [
    "WEIGHTS_DIR",
    "PlainConfig",
    "load_arrays",
    "load_checkpoint",
    "publish",
    "save_checkpoint",
    "sha256",
    "shipped",
]

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"


class PlainConfig:
    """Mixin for the networks' frozen config dataclasses: stored in a checkpoint as plain
    data (tuples as lists), rebuilt from it with unknown fields refused."""

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cast("DataclassInstance", self)).items()}

    @classmethod
    def from_dict(cls, data: dict):
        from dataclasses import fields

        unknown = set(data) - {f.name for f in fields(cast("type[DataclassInstance]", cls))}
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(sorted(unknown))}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(path: Path, fmt: str, config: dict, state_dict: dict, provenance: dict) -> None:
    import torch

    buf = io.BytesIO()
    torch.save({"format": fmt, "config": config, "state_dict": state_dict, "provenance": provenance}, buf)
    write_bytes_atomic(path, buf.getvalue())


def _expected_sums() -> dict[str, str]:
    sums = WEIGHTS_DIR / "SHA256SUMS"
    if not sums.is_file():
        return {}
    pairs = (line.split() for line in sums.read_text().splitlines() if line.strip())
    return {name: digest for digest, name in pairs}


def shipped(name: str) -> Path:
    """Path of a shipped weights file, checked against its recorded checksum."""
    path = WEIGHTS_DIR / name
    if not path.is_file():
        raise WeightsError(
            str(path), "shipped weights are missing (reinstall the package, or train them: autosweep train)"
        )
    expected = _expected_sums().get(name)
    if expected is None:
        raise WeightsError(str(path), "no checksum recorded in weights/SHA256SUMS")
    if sha256(path) != expected:
        raise WeightsError(str(path), "checksum does not match weights/SHA256SUMS (corrupt or replaced file)")
    return path


def load_checkpoint(path: Path, fmt: str) -> dict:
    """Read a checkpoint of format ``fmt`` as tensors and plain data only."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise WeightsError(str(path), "weights file not found")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as err:
        raise WeightsError(str(path), f"not a readable weights file ({type(err).__name__})") from err
    return _checked(data, path, fmt)


def _checked(data, path: Path, fmt: str) -> dict:
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise WeightsError(str(path), f"expected weights of format '{fmt}', got '{got}'")
    for key in ("config", "state_dict", "provenance"):
        if not isinstance(data.get(key), dict):
            raise WeightsError(str(path), f"weights file lacks its '{key}'")
    return data


#: numpy's dtype of each storage class a checkpoint may name (torch's zip format).
_STORAGES = {
    "FloatStorage": "<f4",
    "DoubleStorage": "<f8",
    "HalfStorage": "<f2",
    "LongStorage": "<i8",
    "IntStorage": "<i4",
    "ShortStorage": "<i2",
    "CharStorage": "i1",
    "ByteStorage": "u1",
    "BoolStorage": "?",
}


def _rebuild_array(storage, offset: int, size: tuple, stride: tuple, *_):
    """``torch._utils._rebuild_tensor_v2`` for numpy: a copy of the strided view."""
    import numpy as np

    item = storage.dtype.itemsize
    return np.lib.stride_tricks.as_strided(storage[offset:], size, [s * item for s in stride]).copy()


def _array_unpickler(archive, prefix: str):
    """An unpickler of ``data.pkl`` that knows plain data, ordered dicts and tensors only
    (as numpy arrays read from ``archive``); any other class is refused, as
    ``torch.load(weights_only=True)`` refuses it."""
    import collections
    import pickle

    import numpy as np

    class Unpickler(pickle.Unpickler):
        def find_class(self, module: str, name: str):
            if (module, name) == ("collections", "OrderedDict"):
                return collections.OrderedDict
            if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
                return _rebuild_array
            if module == "torch" and name in _STORAGES:
                return np.dtype(_STORAGES[name])
            raise pickle.UnpicklingError(f"{module}.{name} is not plain data")

        def persistent_load(self, pid):
            kind, dtype, key, _location, numel = pid
            if kind != "storage" or not isinstance(dtype, np.dtype):
                raise pickle.UnpicklingError(f"unknown storage {kind!r}")
            return np.frombuffer(archive.read(f"{prefix}/data/{key}"), dtype, count=numel)

    return Unpickler(io.BytesIO(archive.read(f"{prefix}/data.pkl")))


def load_arrays(path: Path, fmt: str) -> dict:
    """:func:`load_checkpoint` without torch: the same checkpoint, its tensors as numpy
    arrays (the same bytes). Reads torch's zip format (``torch.save`` since 1.6) with an
    unpickler that admits plain data and tensors only, so that the networks that run in
    numpy need no torch import."""
    import pickle
    import zipfile

    path = Path(path)
    if not path.is_file():
        raise WeightsError(str(path), "weights file not found")
    try:
        with zipfile.ZipFile(path) as archive:
            prefix = archive.namelist()[0].split("/")[0]
            order = archive.read(f"{prefix}/byteorder").decode().strip()
            if order != "little":
                raise ValueError(f"{order}-endian tensors")
            data = _array_unpickler(archive, prefix).load()
    except (pickle.UnpicklingError, zipfile.BadZipFile, KeyError, EOFError, ValueError, TypeError, OSError) as err:
        raise WeightsError(str(path), f"not a readable weights file ({type(err).__name__})") from err
    return _checked(data, path, fmt)


def publish(checkpoint: Path, name: str, fmt: str) -> str:
    """Copy a trained checkpoint of this machine into the shipped weights, as plain data,
    and record its SHA-256.

    ``python -c "from recognition.vision.weights import publish; print(publish('runs/geonet/geonet.pt', 'geonet.pt', 'autosweep.geonet/1'))"``
    """
    import torch
    from torch.torch_version import TorchVersion

    # Early runs stored torch's version object, not its string; a local run is trusted
    # to hold that one class, and the published file holds plain data only.
    with torch.serialization.safe_globals([TorchVersion]):
        data = torch.load(Path(checkpoint), map_location="cpu", weights_only=True)
    if data.get("format") != fmt:
        raise WeightsError(str(checkpoint), f"expected weights of format '{fmt}', got '{data.get('format')}'")
    data["provenance"]["torch"] = str(data["provenance"].get("torch", ""))
    buf = io.BytesIO()
    torch.save(data, buf)
    blob = buf.getvalue()
    if len(blob) > 20 * 2**20:
        raise WeightsError(str(checkpoint), f"{len(blob) / 2**20:.1f} MB is over the 20 MB the repository allows")
    write_bytes_atomic(WEIGHTS_DIR / name, blob)
    load_checkpoint(WEIGHTS_DIR / name, fmt)
    sums = _expected_sums()
    sums[name] = hashlib.sha256(blob).hexdigest()
    from autosweep_cad.staging import write_text_atomic

    write_text_atomic(WEIGHTS_DIR / "SHA256SUMS", "".join(f"{d}  {n}\n" for n, d in sorted(sums.items())))
    write_text_atomic(WEIGHTS_DIR / "README.md", provenance_table())
    return f"{name}: {data['provenance'].get('steps')} steps, sha256 {sums[name]}"


def provenance_table() -> str:
    """Markdown: every shipped checkpoint with its checksum and what made it."""
    import torch

    lines = [
        "# Shipped weights",
        "",
        "Written by `recognition.vision.weights.publish` from the checkpoints of `autosweep train`;",
        "each file is checked against `SHA256SUMS` when loaded, and read as tensors only.",
        "",
        "| file | MB | steps | training time | made by | commit | validation (held-out seed) | sha256 |",
        "|---|---:|---:|---:|---|---|---|---|",
    ]
    sums = _expected_sums()
    for name in sorted(sums):
        path = WEIGHTS_DIR / name
        prov = torch.load(path, map_location="cpu", weights_only=True)["provenance"]
        metrics = ", ".join(
            f"{k} {v:.3f}"
            for k, v in prov.get("metrics", {}).items()
            if k.endswith("mean") or k in ("accuracy", "curved_recall", "iou_coarse", "iou_refined")
        )
        cfg = prov.get("config", {})
        made, steps, seconds = f"`{prov.get('command')}`", prov.get("steps", 0), prov.get("train_seconds", 0)
        # A run continued from a checkpoint: the whole chain, first run first.
        init = prov.get("init")
        while init:
            made = f"`{init.get('command')}` ({init.get('steps')} steps), then " + made
            steps += init.get("steps", 0)
            seconds += init.get("train_seconds", 0)
            init = init.get("init")
        lines.append(
            f"| `{name}` | {path.stat().st_size / 2**20:.2f} | {steps} | {seconds / 60:.0f} min | "
            f"{made} (data: `{_sets(cfg.get('train_set'))}`, seed {cfg.get('seed')}) | {prov.get('commit')} | {metrics} | `{sums[name][:16]}…` |"
        )
    lines += [
        "",
        "The data: `autosweep synth 5000 -o data/train --seed 1000`, `autosweep synth 300 -o data/val --seed 2000`,"
        " for the GeoNet's sixth run `autosweep synth 2500 -o data/train_busy --seed 5000 --busy`, and for its"
        " seventh the first 1400 scenes of the first set with `python -m recognition.synth.library data/photos`,"
        " `autosweep synth 2400 -o data/train_photo --seed 8000 --style photographic` and"
        " `autosweep synth 300 -o data/val_photo --seed 8500 --style photographic`"
        " (the photo library's images and licences: docs/synthetic-data.md).",
        "",
    ]
    return "\n".join(lines)


def _sets(train_set) -> str | None:
    return train_set if isinstance(train_set, str) or train_set is None else " + ".join(train_set)
