"""What every training run shares: its config (read from TOML) and the job base class.

One config dataclass for every network's run, read from a TOML file (``--config``), so a
run is reproducible from its file and seed. Each network's job
(:mod:`recognition.training.geonet_job`, :mod:`.refine_job`, :mod:`.trajectory_job`)
subclasses :class:`Job`; :func:`recognition.training.loop.train` drives it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import tomllib

from autosweep_cad.errors import BadInputError

if TYPE_CHECKING:
    import torch

__all__ = ["TASKS", "Job", "TrainConfig", "load_config"]

TASKS = ("geonet", "refine", "trajectory")
DEVICES = ("cpu", "cuda", "auto")


@dataclass(frozen=True)
class TrainConfig:
    task: str = "geonet"
    #: `autosweep synth` folders to train on (one, or a list trained on as one) and to
    #: validate on (a different seed).
    train_set: str | list[str] = "data/train"
    val_set: str = "data/val"
    #: Where the packed array caches go (one subfolder per set).
    cache_dir: str = "data/cache"
    out: str = "runs/geonet"
    seed: int = 0
    steps: int = 4000
    batch: int = 8
    #: Training crop (pixels) cut from the cached images after random scaling.
    crop: int = 192
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup: int = 200
    log_every: int = 25
    eval_every: int = 500
    #: Validation images scored at each evaluation.
    eval_images: int = 200
    threads: int = 2
    #: Data-loading processes beside the training one.
    workers: int = 1
    #: The network's own config (a dict of the network config's fields).
    net: dict = field(default_factory=dict)
    #: GeoNet only: weights of the centre heat-map loss and of the cuboid class.
    center_weight: float = 1.0
    cuboid_weight: float = 1.0
    #: A checkpoint to start from (training goes on from its weights with a fresh
    #: schedule); its provenance is kept in the new one's.
    init: str = ""
    #: Stop after this many steps of the ``steps``-long schedule (0: at its end), with
    #: the checkpoint of that step: a run cut short reproduced as it was.
    stop_after: int = 0
    #: Where the network trains: ``cpu``, ``cuda`` (GeoNet only, with a CUDA build of
    #: torch; the pinned one is the CPU wheel), or ``auto`` (cuda where torch sees one,
    #: for GeoNet; the cpu for the others).
    #: The checkpoint is the same file either way (its tensors on the CPU).
    device: str = "cpu"

    def check(self) -> TrainConfig:
        if self.task not in TASKS:
            raise BadInputError("task", f"unknown task '{self.task}' (choose from {', '.join(TASKS)})")
        for name in ("steps", "batch", "crop", "log_every", "eval_every", "eval_images", "threads"):
            if getattr(self, name) <= 0:
                raise BadInputError(name, f"must be > 0 (got {getattr(self, name)})")
        if not (0 < self.lr < 1):
            raise BadInputError("lr", f"must be within (0, 1) (got {self.lr})")
        if not 0 <= self.stop_after <= self.steps:
            raise BadInputError("stop_after", f"must be within 0..steps (got {self.stop_after})")
        if self.device not in DEVICES:
            raise BadInputError("device", f"must be one of {', '.join(DEVICES)} (got {self.device!r})")
        if self.device == "cuda" and self.task != "geonet":
            raise BadInputError("device", f"cuda trains GeoNet only; {self.task} trains on the cpu")
        if (
            not isinstance(self.train_set, (str, list))
            or not self.train_sets
            or not all(isinstance(s, str) and s for s in self.train_sets)
        ):
            raise BadInputError(
                "train_set", f"must be a folder or a non-empty list of folders (got {self.train_set!r})"
            )
        return self

    @property
    def train_sets(self) -> list[str]:
        """``train_set`` as a list (one folder or several)."""
        return [self.train_set] if isinstance(self.train_set, str) else list(self.train_set)


class Job:
    """What every training job shares: batches drawn epoch after epoch, and its checkpoint.

    A job sets ``cfg``, ``net``, ``net_cfg`` (with ``to_dict``), ``optimizer`` and
    ``data`` (a torch ``Dataset`` with an ``epoch`` attribute its items are drawn with),
    and implements ``step(batch)`` and ``evaluate()``.
    """

    FORMAT = ""
    cfg: TrainConfig
    net: Any  # the network (a torch nn.Module of the job's own class)
    net_cfg: Any  # the network's config dataclass (a PlainConfig)
    optimizer: torch.optim.Optimizer
    data: Any  # a torch Dataset with an ``epoch`` attribute
    #: Where ``net`` and each batch are (:meth:`to_device`); a job's ``evaluate`` takes
    #: its outputs back to the CPU.
    device: str = "cpu"

    def to_device(self, device: str) -> None:
        """The network moved to ``device`` (before the first step: the optimizer holds
        the same parameters, moved in place, and has no state yet)."""
        self.net.to(device)
        self.device = device

    def _caches(self) -> tuple[dict, dict]:
        """The packed training and validation sets (packed on first use)."""
        from recognition.training.dataset import build_cache, stack_caches

        root = Path(self.cfg.cache_dir)
        train = stack_caches([build_cache(Path(s), root / Path(s).name) for s in self.cfg.train_sets])
        return train, build_cache(Path(self.cfg.val_set), root / Path(self.cfg.val_set).name)

    def _optimizer(self):
        import torch

        return torch.optim.AdamW(self.net.parameters(), lr=self.cfg.lr, weight_decay=self.cfg.weight_decay)

    def batches(self):
        import torch
        from torch.utils.data import DataLoader

        epoch = 0
        while True:
            self.data.epoch = epoch
            # Shuffled from the seed and the epoch: the same run draws the same batches.
            gen = torch.Generator().manual_seed(self.cfg.seed * 1000 + epoch)
            yield from DataLoader(
                self.data,
                batch_size=self.cfg.batch,
                shuffle=True,
                drop_last=True,
                num_workers=self.cfg.workers,
                generator=gen,
                worker_init_fn=_one_thread,
                pin_memory=self.device != "cpu",
            )
            epoch += 1

    def save(self, path: Path, provenance: dict) -> None:
        from recognition.vision.weights import save_checkpoint

        state = {k: v.detach().cpu() for k, v in self.net.state_dict().items()}
        save_checkpoint(path, self.FORMAT, self.net_cfg.to_dict(), state, provenance)


def _one_thread(_worker: int) -> None:
    import torch

    # Loader processes must not fight the training thread for the cores.
    torch.set_num_threads(1)


def load_config(path: Path | None, **overrides) -> TrainConfig:
    """A :class:`TrainConfig` from a TOML file (all keys optional) and CLI overrides."""
    data: dict = {}
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError as err:
            raise BadInputError(str(path), "config file not found") from err
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise BadInputError(str(path), f"not a TOML file ({err})") from err
    known = {f.name for f in fields(TrainConfig)}
    unknown = set(data) - known
    if unknown:
        raise BadInputError(str(path), f"unknown config key(s): {', '.join(sorted(unknown))}")
    try:
        cfg = TrainConfig(**data)
    except TypeError as err:
        raise BadInputError(str(path), str(err)) from err
    return replace(cfg, **{k: v for k, v in overrides.items() if v is not None}).check()
