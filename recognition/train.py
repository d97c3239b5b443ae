"""``autosweep train``: train the recognition networks on `autosweep synth` data, on a CPU.

One config dataclass per network, read from a TOML file (``--config``), so a run is
reproducible from its file and seed. Every run writes into its ``out`` folder:

- ``<task>.pt``         the checkpoint (see :mod:`recognition.weights`), rewritten at
                        every evaluation, so a stopped run keeps its last good weights
- ``log.jsonl``         one line per logged step: losses, learning rate, seconds; one per
                        evaluation: the validation metrics
- ``curves.png``        loss and validation curves against training time

Tasks: ``geonet`` (stage 1 segmentation, :mod:`recognition.geonet`), ``refine`` (the
boundary refinement, :mod:`recognition.refine`) and ``trajectory`` (the straight/curved
LeNet, :mod:`recognition.trajectory_class`).
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import tomllib

from autosweep_cad.errors import BadInputError

__all__ = ["TrainConfig", "load_config", "train"]

TASKS = ("geonet", "refine", "trajectory")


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
        if not isinstance(self.train_set, (str, list)) or not self.train_sets or not all(isinstance(s, str) and s for s in self.train_sets):
            raise BadInputError("train_set", f"must be a folder or a non-empty list of folders (got {self.train_set!r})")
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

    def _caches(self) -> tuple[dict, dict]:
        """The packed training and validation sets (packed on first use)."""
        from .dataset import build_cache, stack_caches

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
            yield from DataLoader(self.data, batch_size=self.cfg.batch, shuffle=True, drop_last=True, num_workers=self.cfg.workers, generator=gen, worker_init_fn=_one_thread)
            epoch += 1

    def save(self, path: Path, provenance: dict) -> None:
        from .weights import save_checkpoint

        save_checkpoint(path, self.FORMAT, self.net_cfg.to_dict(), self.net.state_dict(), provenance)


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


class _Log:
    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.file = path.open("a")

    def write(self, row: dict) -> None:
        self.file.write(json.dumps(row) + "\n")
        self.file.flush()


def _git_commit() -> str:
    """HEAD, with ``+dirty`` when the code being trained differs from it."""
    here = Path(__file__).parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True, cwd=here).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], capture_output=True, text=True, check=True, cwd=here).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def _schedule(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up, then cosine decay to 2% of the peak."""
    if step < cfg.warmup:
        return (step + 1) / cfg.warmup
    t = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return 0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * t))


@contextmanager
def _denormals_flushed():
    """Flush denormal floats to zero inside, as before outside.

    Denormals slow CPU convolutions several-fold once weights get small. The flag is the
    whole process's, and left on it breaks other code: scipy's balanced cKDTree build
    then recursed without end on some inputs (23 GB, then a crash, in the tests)."""
    import torch

    was = bool(np.array([1e-310]) * 1.0 == 0.0)
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(was)


def train(cfg: TrainConfig, *, progress: bool = True, command: str = "") -> dict:
    """Run one training job; returns the final validation metrics."""
    with _denormals_flushed():
        return _train(cfg, progress=progress, command=command)


def _train(cfg: TrainConfig, *, progress: bool, command: str) -> dict:
    import torch

    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    if cfg.task == "geonet":
        from .train_geonet import GeoNetJob as Job
    elif cfg.task == "refine":
        from .refine import RefineJob as Job
    else:
        from .trajectory_class import TrajectoryJob as Job
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    log = _Log(out / "log.jsonl")
    job = Job(cfg)
    provenance = {"command": command, "config": asdict(cfg), "commit": _git_commit(), "torch": str(torch.__version__)}
    if cfg.init:
        from .weights import load_checkpoint

        start = load_checkpoint(Path(cfg.init), job.FORMAT)
        if start["config"] != job.net_cfg.to_dict():
            raise BadInputError("init", f"{cfg.init} was trained with another network config")
        job.net.load_state_dict(start["state_dict"])
        provenance["init"] = start["provenance"]

    from tqdm import tqdm

    bar = tqdm(total=cfg.stop_after or cfg.steps, desc=f"train {cfg.task}", unit="step", disable=not progress)
    t0 = time.perf_counter()
    metrics: dict = {}
    sums: dict[str, float] = {}
    last = cfg.stop_after or cfg.steps
    for step, batch in enumerate(job.batches()):
        if step >= last:
            break
        lr = cfg.lr * _schedule(step, cfg)
        for g in job.optimizer.param_groups:
            g["lr"] = lr
        losses = job.step(batch)
        for k, v in losses.items():
            sums[k] = sums.get(k, 0.0) + v
        bar.update(1)
        if (step + 1) % cfg.log_every == 0:
            row = {"step": step + 1, "seconds": round(time.perf_counter() - t0, 1), "lr": lr, **{k: v / cfg.log_every for k, v in sums.items()}}
            log.write(row)
            bar.set_postfix(loss=f"{row['loss']:.3f}")
            sums = {}
        if (step + 1) % cfg.eval_every == 0 or step + 1 == last:
            metrics = job.evaluate()
            seconds = time.perf_counter() - t0
            log.write({"step": step + 1, "seconds": round(seconds, 1), "eval": metrics})
            job.save(out / f"{cfg.task}.pt", {**provenance, "steps": step + 1, "train_seconds": round(seconds, 1), "metrics": metrics})
            plot_curves(out / "log.jsonl", out / "curves.png", title=cfg.task)
            bar.write(f"step {step + 1}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items() if isinstance(v, float)))
    bar.close()
    return metrics


def plot_curves(log_path: Path, png: Path, *, title: str) -> None:
    """Training loss and validation metrics against training time (minutes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    # A resumed or restarted run appends; plot the last run only.
    starts = [i for i, r in enumerate(rows) if i and r["step"] < rows[i - 1]["step"]]
    rows = rows[starts[-1] :] if starts else rows
    train_rows = [r for r in rows if "loss" in r]
    eval_rows = [r for r in rows if "eval" in r]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    if train_rows:
        t = [r["seconds"] / 60 for r in train_rows]
        for k in [k for k in train_rows[0] if k.startswith("loss")]:
            a.plot(t, [r[k] for r in train_rows], label=k, lw=1)
        a.set_yscale("log")
        a.set_xlabel("training time (min)")
        a.set_title(f"{title}: training losses")
        a.legend(fontsize=7)
    if eval_rows:
        t = [r["seconds"] / 60 for r in eval_rows]
        for k, v in eval_rows[-1]["eval"].items():
            if isinstance(v, float) and 0 <= v <= 1:
                b.plot(t, [r["eval"].get(k, np.nan) for r in eval_rows], "o-", label=k, ms=3)
        b.set_ylim(0, 1)
        b.set_xlabel("training time (min)")
        b.set_title("validation (held-out seed)")
        b.legend(fontsize=7)
        b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
