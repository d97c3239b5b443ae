"""``autosweep train``: train the recognition networks on `autosweep synth` data, on a CPU
(or GeoNet on a GPU where torch sees one: the config's ``device``).

One config dataclass per network, read from a TOML file (``--config``), so a run is
reproducible from its file and seed. Every run writes into its ``out`` folder:

- ``<task>.pt``         the checkpoint (see :mod:`recognition.vision.weights`), rewritten at
                        every evaluation, so a stopped run keeps its last good weights
- ``log.jsonl``         one line per logged step: losses, learning rate, seconds; one per
                        evaluation: the validation metrics
- ``curves.png``        loss and validation curves against training time

Tasks: ``geonet`` (stage 1 segmentation, :mod:`recognition.vision.geonet`), ``refine`` (the
boundary refinement, :mod:`recognition.vision.refine`) and ``trajectory`` (the straight/curved
LeNet, :mod:`recognition.vision.trajectory_class`).
"""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import time
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import numpy as np

from autosweep_cad.errors import BadInputError
from recognition.training.job import TrainConfig, load_config

__all__ = ["TrainConfig", "load_config", "train"]

#: One training job per network, picked by the config's ``task``.
JOBS = {
    "geonet": ("recognition.training.geonet_job", "GeoNetJob"),
    "refine": ("recognition.training.refine_job", "RefineJob"),
    "trajectory": ("recognition.training.trajectory_job", "TrajectoryJob"),
}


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
    here = Path(__file__).resolve().parents[1]  # recognition/: the networks and their training
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True, cwd=here
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "."], capture_output=True, text=True, check=True, cwd=here
        ).stdout.strip()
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
    module, name = JOBS[cfg.task]
    Job = getattr(importlib.import_module(module), name)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    log = _Log(out / "log.jsonl")
    job = Job(cfg)
    provenance = {"command": command, "config": asdict(cfg), "commit": _git_commit(), "torch": str(torch.__version__)}
    if cfg.init:
        from recognition.vision.weights import load_checkpoint

        start = load_checkpoint(Path(cfg.init), job.FORMAT)
        if start["config"] != job.net_cfg.to_dict():
            raise BadInputError("init", f"{cfg.init} was trained with another network config")
        job.net.load_state_dict(start["state_dict"])
        provenance["init"] = start["provenance"]

    device = _device(cfg.device, cfg.task)
    job.to_device(device)
    provenance["device"] = device if device == "cpu" else f"{device} ({torch.cuda.get_device_name()})"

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
        losses = job.step(_moved(batch, device))
        for k, v in losses.items():
            sums[k] = sums.get(k, 0.0) + v
        bar.update(1)
        if (step + 1) % cfg.log_every == 0:
            row = {
                "step": step + 1,
                "seconds": round(time.perf_counter() - t0, 1),
                "lr": lr,
                **{k: v / cfg.log_every for k, v in sums.items()},
            }
            log.write(row)
            bar.set_postfix(loss=f"{row['loss']:.3f}")
            sums = {}
        if (step + 1) % cfg.eval_every == 0 or step + 1 == last:
            metrics = job.evaluate()
            seconds = time.perf_counter() - t0
            log.write({"step": step + 1, "seconds": round(seconds, 1), "eval": metrics})
            record = {**provenance, "steps": step + 1, "train_seconds": round(seconds, 1), "metrics": metrics}
            job.save(out / f"{cfg.task}.pt", record)
            # Every evaluated step is kept, so the checkpoint shipped can be the one that
            # validated best (on held-out synthetic scenes), not merely the last.
            job.save(out / f"{cfg.task}_step{step + 1:06d}.pt", record)
            plot_curves(out / "log.jsonl", out / "curves.png", title=cfg.task)
            bar.write(
                f"step {step + 1}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items() if isinstance(v, float))
            )
    bar.close()
    return metrics


def _device(asked: str, task: str) -> str:
    """``cpu`` or ``cuda`` for a config's ``device`` (``auto``: cuda where torch sees one
    and the task trains there, GeoNet; see :meth:`TrainConfig.check`)."""
    import torch

    if asked == "cuda" and not torch.cuda.is_available():
        raise BadInputError("device", "cuda was asked for, but torch sees no GPU here")
    if asked == "auto":
        asked = "cuda" if task == "geonet" and torch.cuda.is_available() else "cpu"
    if asked == "cuda":
        # The convolutions' TF32 (cuDNN's default) and the matrix products' too.
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.benchmark = True  # one crop size: the fastest kernels found once
    return asked


def _moved(batch, device: str):
    """A batch (tensors, or a dict, tuple or list of them) on ``device``."""
    if device == "cpu":
        return batch
    if isinstance(batch, dict):
        return {k: _moved(v, device) for k, v in batch.items()}
    if isinstance(batch, (tuple, list)):
        return type(batch)(_moved(v, device) for v in batch)
    return batch.to(device, non_blocking=True)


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
