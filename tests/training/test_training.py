"""Training: the refinement's degraded inputs, stacked caches, a short run on two sets and
the config's mistakes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from recognition.metrics import mask_iou
from recognition.synth.engine import SynthConfig
from recognition.training.refine_job import degrade
from recognition.vision.geonet import FORMAT as GEONET_FORMAT
from recognition.vision.weights import (
    load_checkpoint,
)


def test_degraded_masks_are_coarse_but_close():
    rng = np.random.default_rng(0)
    mask = np.zeros((128, 128), bool)
    mask[30:90, 40:100] = True
    prob = degrade(mask, rng)
    assert prob.shape == mask.shape and 0 <= prob.min() and prob.max() <= 1
    assert 0.75 < mask_iou(prob >= 0.5, mask) < 1.0


def test_stacked_caches_read_as_one_set():
    from recognition.training.dataset import Stacked, stack_caches

    a = {k: np.arange(3 * 2).reshape(3, 2) for k in ("image", "body", "profile", "classes", "curved")}
    b = {k: 100 + np.arange(2 * 2).reshape(2, 2) for k in a}
    s = stack_caches([a, b])
    assert isinstance(s["image"], Stacked) and len(s["image"]) == 5
    assert (
        s["body"][2].tolist() == [4, 5] and s["body"][3].tolist() == [100, 101] and s["body"][4].tolist() == [102, 103]
    )
    with pytest.raises(IndexError):
        s["body"][5]
    assert stack_caches([a]) is a


def _tiny_run(tmp_path, device: str = "cpu"):
    """A tiny GeoNet's config on two tiny sets (3 steps of a 6-step schedule)."""
    from recognition.synth.engine import generate
    from recognition.training.job import load_config

    generate(SynthConfig(count=3, seed=1, size=64, workers=1), tmp_path / "a", progress=False)
    generate(SynthConfig(count=2, seed=2, size=64, workers=1, busy=True), tmp_path / "b", progress=False)
    generate(SynthConfig(count=2, seed=3, size=64, workers=1), tmp_path / "v", progress=False)
    toml = tmp_path / "tiny.toml"
    toml.write_text(
        f'train_set = ["{tmp_path / "a"}", "{tmp_path / "b"}"]\nval_set = "{tmp_path / "v"}"\ncache_dir = "{tmp_path / "cache"}"\n'
        f'out = "{tmp_path / "run"}"\nsteps = 6\nstop_after = 3\nbatch = 2\ncrop = 64\nwarmup = 1\nlog_every = 1\neval_every = 100\n'
        f'eval_images = 2\nthreads = 1\nworkers = 0\ndevice = "{device}"\n'
        "[net]\ninput_size = 64\nwidths = [4, 4, 4, 4, 4]\nblocks = [1, 1, 1, 1, 1]\ndecoder = 4\n"
    )
    return load_config(toml)


def test_training_on_two_sets_stops_where_told_and_records_it(tmp_path):
    # A few steps of a tiny GeoNet on two tiny sets: the checkpoint and the log come
    # out, the run stops at stop_after within its longer schedule, and the provenance
    # says how far it went, on what and where ("auto": the cpu without a GPU).
    import torch

    from recognition.training.loop import train

    metrics = train(_tiny_run(tmp_path, "auto"), progress=False)
    assert "iou_mean" in metrics
    # Training flushes denormals to zero, and gives the process its floats back after.
    assert np.array([1e-310])[0] * 1.0 > 0
    ckpt = load_checkpoint(tmp_path / "run" / "geonet.pt", GEONET_FORMAT)
    assert ckpt["provenance"]["steps"] == 3 and ckpt["provenance"]["config"]["train_set"] == [
        str(tmp_path / "a"),
        str(tmp_path / "b"),
    ]
    assert ckpt["provenance"]["device"] == ("cpu" if not torch.cuda.is_available() else ckpt["provenance"]["device"])
    rows = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "loss" in r] == [1, 2, 3]
    # Both training sets were packed (and the validation set), each in its own cache.
    assert {d.name: json.loads((d / "cache.json").read_text())["count"] for d in (tmp_path / "cache").iterdir()} == {
        "a": 3,
        "b": 2,
        "v": 2,
    }


def test_training_config_mistakes_are_named(tmp_path):
    from autosweep_cad.errors import BadInputError
    from recognition.training.job import load_config

    bad = tmp_path / "bad.toml"
    bad.write_text("steps = 10\nstop_after = 11\n")
    with pytest.raises(BadInputError, match="stop_after"):
        load_config(bad)
    bad.write_text("train_set = []\n")
    with pytest.raises(BadInputError, match="train_set"):
        load_config(bad)
    bad.write_text("stepz = 3\n")
    with pytest.raises(BadInputError, match="unknown config key"):
        load_config(bad)


def test_cuda_is_refused_in_one_line_where_it_cannot_train(tmp_path):
    import torch

    from autosweep_cad.errors import BadInputError
    from recognition.training.job import load_config
    from recognition.training.loop import train

    bad = tmp_path / "bad.toml"
    bad.write_text('device = "tpu"\n')
    with pytest.raises(BadInputError, match=r"^device: must be one of cpu, cuda, auto \(got 'tpu'\)$"):
        load_config(bad)
    bad.write_text('task = "refine"\ndevice = "cuda"\n')
    with pytest.raises(BadInputError, match=r"^device: cuda trains GeoNet only; refine trains on the cpu$"):
        load_config(bad)
    if not torch.cuda.is_available():
        with pytest.raises(BadInputError, match=r"^device: cuda was asked for, but torch sees no GPU here$"):
            train(_tiny_run(tmp_path, "cuda"), progress=False)


@pytest.mark.skipif("not __import__('torch').cuda.is_available()", reason="needs a GPU and a CUDA build of torch")
def test_a_run_on_the_gpu_writes_the_same_cpu_checkpoint(tmp_path):
    from recognition.training.loop import train

    assert "iou_mean" in train(_tiny_run(tmp_path, "cuda"), progress=False)
    ckpt = load_checkpoint(tmp_path / "run" / "geonet.pt", GEONET_FORMAT)
    assert ckpt["provenance"]["device"].startswith("cuda (")
    # Read as it was written (load_checkpoint maps to the cpu): its tensors were moved off the GPU.
    raw = __import__("torch").load(tmp_path / "run" / "geonet.pt", weights_only=True)
    assert all(v.device.type == "cpu" for v in raw["state_dict"].values())
