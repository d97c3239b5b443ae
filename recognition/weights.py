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

from autosweep_cad.errors import WeightsError
from autosweep_cad.staging import write_bytes_atomic

__all__ = ["WEIGHTS_DIR", "save_checkpoint", "load_checkpoint", "shipped", "sha256"]

WEIGHTS_DIR = Path(__file__).with_name("weights")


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
        raise WeightsError(str(path), "shipped weights are missing (reinstall the package, or train them: autosweep train)")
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
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise WeightsError(str(path), f"expected weights of format '{fmt}', got '{got}'")
    for key in ("config", "state_dict", "provenance"):
        if not isinstance(data.get(key), dict):
            raise WeightsError(str(path), f"weights file lacks its '{key}'")
    return data
