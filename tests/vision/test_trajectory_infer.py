"""The straight/curved LeNet without torch: the checkpoint read as numpy arrays is the
checkpoint torch reads, and the numpy forward pass is torch's to within float32 error."""

from __future__ import annotations

import io
import pickle
import zipfile

import numpy as np
import pytest
import torch

from autosweep_cad.errors import WeightsError
from recognition.vision.trajectory_class import FORMAT, LeNet, LeNetConfig, crop_body
from recognition.vision.trajectory_infer import TrajectoryClassifier, lenet_forward
from recognition.vision.weights import load_arrays, load_checkpoint, save_checkpoint, shipped

SHIPPED = {"geonet.pt": "autosweep.geonet/1", "refine.pt": "autosweep.refine/1", "trajectory.pt": FORMAT}
#: |p(curved), numpy - p(curved), torch|: torch's float32 rounding against numpy's float64
#: (measured at most 4.3e-7 over the 481 bodies of `autosweep synth 300 --seed 2000`).
P_TOLERANCE = 1e-5


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_the_arrays_are_the_tensors_torch_reads(name):
    path = shipped(name)
    arrays, tensors = load_arrays(path, SHIPPED[name]), load_checkpoint(path, SHIPPED[name])
    assert arrays["config"] == tensors["config"] and arrays["provenance"] == tensors["provenance"]
    assert list(arrays["state_dict"]) == list(tensors["state_dict"])
    for key, t in tensors["state_dict"].items():
        a = arrays["state_dict"][key]
        assert a.dtype == t.numpy().dtype and a.shape == tuple(t.shape) and np.array_equal(a, t.numpy()), key


def test_strided_and_offset_tensors_are_read_as_torch_reads_them(tmp_path):
    # A transposed view and a slice share one storage at an offset: torch.save keeps both.
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6)
    state = {"t": base.t(), "s": base[1:, 2:], "i": torch.tensor([3, -1]), "b": torch.tensor([True, False])}
    save_checkpoint(tmp_path / "c.pt", "x/1", {}, state, {})
    arrays = load_arrays(tmp_path / "c.pt", "x/1")["state_dict"]
    for key, t in state.items():
        assert np.array_equal(arrays[key], t.numpy()) and arrays[key].dtype == t.numpy().dtype, key


def test_a_pickle_naming_any_other_class_is_refused(tmp_path):
    # weights_only's rule: a checkpoint that names a class beyond tensors and plain data
    # (here os.system) is refused, unrun.
    path = tmp_path / "evil.pt"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("archive/data.pkl", b"cos\nsystem\n(S'echo pwned'\ntR.")
        zf.writestr("archive/byteorder", "little")
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_arrays(path, FORMAT)
    (tmp_path / "junk.pt").write_bytes(b"not a zip")
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_arrays(tmp_path / "junk.pt", FORMAT)


def test_a_plain_pickle_of_the_wrong_format_is_refused(tmp_path):
    path = tmp_path / "other.pt"
    buf = io.BytesIO()
    pickle.dump({"format": "autosweep.geonet/1", "config": {}, "state_dict": {}, "provenance": {}}, buf, protocol=2)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("archive/data.pkl", buf.getvalue())
        zf.writestr("archive/byteorder", "little")
    with pytest.raises(WeightsError, match="expected weights of format"):
        load_arrays(path, FORMAT)


def _torch_lenet() -> LeNet:
    data = load_checkpoint(shipped("trajectory.pt"), FORMAT)
    net = LeNet(LeNetConfig.from_dict(data["config"]))
    net.load_state_dict(data["state_dict"])
    return net.eval()


def _bodies(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Bars (straight and bent) with an end ellipse, drawn at random sizes and angles."""
    out = []
    yy, xx = np.mgrid[:96, :128]
    for _ in range(n):
        cx, cy, r = rng.uniform(30, 98), rng.uniform(25, 70), rng.uniform(4, 12)
        bend, angle, length = rng.uniform(-0.03, 0.03), rng.uniform(0, np.pi), rng.uniform(20, 60)
        t = np.linspace(-length / 2, length / 2, 80)
        px = cx + t * np.cos(angle) - bend * t**2 * np.sin(angle)
        py = cy + t * np.sin(angle) + bend * t**2 * np.cos(angle)
        d = np.min((xx[..., None] - px) ** 2 + (yy[..., None] - py) ** 2, axis=-1)
        body = d <= r * r
        profile = (xx - px[0]) ** 2 + (yy - py[0]) ** 2 <= (0.8 * r) ** 2
        out.append((body, profile))
    return out


def test_the_numpy_forward_pass_is_torchs():
    net, clf = _torch_lenet(), TrajectoryClassifier()
    checked = 0
    for body, profile in _bodies(np.random.default_rng(7), 40):
        x = crop_body(body, profile)
        assert x is not None
        with torch.no_grad():
            logit = float(net(torch.from_numpy(x)[None])[0])
        assert lenet_forward(clf.state, x) == pytest.approx(logit, abs=1e-4)
        assert abs(clf.p_curved(body, profile) - 1 / (1 + np.exp(-logit))) < P_TOLERANCE
        checked += 1
    assert checked == 40
    empty = np.zeros((20, 20), bool)
    assert clf.p_curved(empty, empty) == 0.5  # no body to crop: no opinion
