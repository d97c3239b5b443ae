"""`autosweep batch`: inputs and names, a local cluster, a real scheduler + workers on
loopback with workers killed mid-batch, and an interrupted batch resumed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from autosweep_cad.cli import main
from autosweep_cad.pipeline import batch as batch_mod
from autosweep_cad.pipeline import run as run_mod
from autosweep_cad.pipeline.batch import DONE, NO_RECOGNITION, REPORT, find_photos, plan_jobs, run_batch

SCENES = 8
RUN_ARGS = ["--fov", "40"]  # a given focal length keeps each photo under a second


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    """A small `autosweep synth` set: scene_000000 .. scene_000007 at 96 px."""
    root = tmp_path_factory.mktemp("set") / "set"
    assert main(["synth", str(SCENES), "-o", str(root), "--seed", "3", "--size", "96", "--workers", "1", "-q"]) == 0
    return root


def _lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / REPORT).read_text().splitlines()]


def _one_line_each(out: Path, expected: int) -> dict[str, dict]:
    recs = _lines(out)
    by_input = {r["input"]: r for r in recs}
    assert len(recs) == len(by_input) == expected, f"{len(recs)} lines for {len(by_input)} photos, expected {expected}"
    return by_input


def _folders(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.is_dir())


# --------------------------------------------------------------------------- planning


def test_inputs_masks_and_safe_unique_names(tmp_path, scenes):
    from PIL import Image

    photos = tmp_path / "photos"
    (photos / "a").mkdir(parents=True)
    (photos / "b").mkdir()
    for p in (
        photos / "a" / "mug.jpg",
        photos / "b" / "mug.jpg",
        photos / "b" / "MUG.png",
        photos / "..jpg",
        photos / "x y;rm -rf.png",
    ):
        Image.new("RGB", (32, 32)).save(p, format="PNG" if p.suffix == ".png" else "JPEG")
    masks = tmp_path / "masks"
    (masks / "mug").mkdir(parents=True)
    listing = tmp_path / "list.txt"
    listing.write_text(
        "# photos\nphotos/a/mug.jpg\n\nphotos/b/mug.jpg\nphotos/b/MUG.png\nphotos/..jpg\nphotos/x y;rm -rf.png\nphotos/a/mug.jpg\nnope.jpg\n"
    )
    found = find_photos([listing], masks_root=masks)
    assert [p.name for p, *_ in found] == ["mug.jpg", "mug.jpg", "MUG.png", "..jpg", "x y;rm -rf.png", "nope.jpg"], (
        "each photo once, in order"
    )
    assert found[0][1] == masks / "mug" and found[3][1] is None and "no masks for" in found[3][2]

    out = tmp_path / "out"
    out.mkdir()
    (out / "photo").symlink_to(tmp_path)  # a link planted in OUT is never written through
    jobs, done = plan_jobs(found, out, resume=False)
    names = [j.name for j in jobs]
    assert names == ["mug", "mug-2", "MUG-3", "photo-2", "x_y_rm_-rf", "nope"], names
    assert not done
    for name in names:
        assert (out / name).resolve().parent == out.resolve()

    # An `autosweep synth` set is one INPUT; a scene folder and its image.jpg are the same photo.
    found = find_photos([scenes, scenes / "scene_000002", scenes / "scene_000003" / "image.jpg"])
    assert len(found) == SCENES
    assert all(m == p.parent / "masks" for p, m, *_ in found)
    assert [j.name for j in plan_jobs(found, tmp_path / "o2", resume=False)[0]] == [
        f"scene_{i:06d}" for i in range(SCENES)
    ]
    # ... and works as --masks-root for its own image files.
    found = find_photos([scenes / "scene_000001" / "image.jpg"], masks_root=scenes)
    assert found[0][1] == scenes / "scene_000001" / "masks"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["nope_dir"], "nope_dir: no such file or folder"),
        (["empty"], "holds no photos"),
        (["empty", "--masks-root", "nope"], "--masks-root must be a folder"),
        (["empty", "--workers", "0"], "--workers: must be 1..256"),
        (["empty", "--fov", "300"], "--fov: must be within 1..170"),
    ],
)
def test_bad_batch_input_is_one_line_exit_2(argv, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    code = main(["batch", *argv, "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and expected in err[0], err
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler_is_bad_input(tmp_path, scenes, capsys, monkeypatch):
    monkeypatch.setattr(batch_mod, "CONNECT_TIMEOUT_S", 1.0)
    code = main(
        ["batch", str(scenes / "scene_000000"), "-o", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9", "-q"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: --scheduler: cannot reach tcp://127.0.0.1:9"), err


# --------------------------------------------------------------------------- local cluster


def test_local_cluster_batch_reports_every_photo_and_resumes(tmp_path, scenes, capsys):
    from PIL import Image

    bad = tmp_path / "in" / "broken" / "image.jpg"  # a scene folder whose photo is broken
    (bad.parent / "masks").mkdir(parents=True)
    bad.write_bytes(b"not a jpeg at all")
    bare = tmp_path / "in" / "bare.png"  # a photo with no masks
    Image.new("RGB", (64, 64), "white").save(bare)
    inputs = [str(scenes / f"scene_00000{i}") for i in range(3)] + [str(bad.parent), str(bare)]
    out = tmp_path / "out"
    code = main(["batch", *inputs, "-o", str(out), "--workers", "2", "-q", *RUN_ARGS])
    _, err = capsys.readouterr()
    assert code == 1, err
    recs = _one_line_each(out, 5)
    for i in range(3):
        r = recs[str(scenes / f"scene_00000{i}" / "image.jpg")]
        assert r["status"] == "ok" and r["parts"] >= 1 and r["out"] == f"scene_00000{i}" and r["seconds"] > 0, r
        assert (out / r["out"] / "model.step").stat().st_size > 0
        assert json.loads((out / r["out"] / DONE).read_text()) == r, "the marker is the report line"
    assert recs[str(bad)]["status"] == "error" and "not a readable image" in recs[str(bad)]["message"]
    if not hasattr(run_mod, "run_photo"):
        assert recs[str(bare)] | {"seconds": 0, "rss_mb": 0, "worker": 0} == {
            "input": str(bare),
            "masks": None,
            "out": None,
            "attempts": 1,
            "status": "error",
            "message": NO_RECOGNITION,
            "parts": 0,
            "seconds": 0,
            "rss_mb": 0,
            "worker": 0,
        }
    assert f"failed: {bad}: error: " in err and "Traceback" not in err
    assert _folders(out) == ["scene_000000", "scene_000001", "scene_000002"], "failed photos leave no folder"

    # Again without --resume: refused, nothing touched.
    assert main(["batch", *inputs, "-o", str(out), "-q"]) == 2
    assert "holds a batch already" in capsys.readouterr().err
    # --resume keeps the complete photos (same files, not rewritten) and reruns the rest.
    before = {n: (out / n / DONE).stat().st_mtime_ns for n in _folders(out)}
    result = run_batch(
        [Path(i) for i in inputs], out, workers=1, resume=True, progress=False, options=batch_mod.RunOptions(fov_deg=40)
    )
    assert result.skipped == 3 and len(result.failed) == 2
    assert {n: (out / n / DONE).stat().st_mtime_ns for n in _folders(out)} == before
    assert _one_line_each(out, 5)[str(bad)]["status"] == "error"


# --------------------------------------------------------------------------- a real cluster on loopback


def _spawn(args: list[str], log: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", *args], stdout=log.open("w"), stderr=subprocess.STDOUT, env=env, start_new_session=True
    )


def _warm(client) -> None:
    """Import what a photo needs on every worker (the first photo would pay it)."""
    client.run(exec, "import build123d, autosweep_cad.pipeline.run")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """`dask scheduler` and two `dask worker`s (with nannies) on 127.0.0.1."""
    from distributed import Client

    d = tmp_path_factory.mktemp("cluster")
    env = dict(os.environ)
    # The driver retries a photo once when its worker dies; the scheduler must not first.
    env.update(DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0", DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    sched_file = d / "scheduler.json"
    client = None
    procs = [
        _spawn(
            [
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            d / "scheduler.log",
            env,
        )
    ]
    try:
        for i in range(2):
            procs.append(
                _spawn(
                    [
                        "distributed.cli.dask_worker",
                        "--scheduler-file",
                        str(sched_file),
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                        "--name",
                        f"w{i}",
                    ],
                    d / f"worker{i}.log",
                    env,
                )
            )
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (d / "scheduler.log").read_text()
            time.sleep(0.2)
        client = Client(scheduler_file=str(sched_file), timeout=30)
        client.wait_for_workers(2, timeout=60)
        _warm(client)
        yield client
    finally:
        if client is not None:
            client.close()
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _wait_idle(client, timeout=60.0) -> None:
    deadline = time.monotonic() + timeout
    while any(client.processing().values()) or len(client.scheduler_info()["workers"]) < 2:
        assert time.monotonic() < deadline, "cluster never went idle"
        time.sleep(0.1)
    _warm(client)


class Killer(threading.Thread):
    """Kills the worker running photo ``name``'s attempt ``k`` for each target, once each."""

    def __init__(self, client, targets: list[tuple[str, int]]):
        super().__init__(daemon=True)
        self.client, self.targets, self.killed, self.stop = client, list(targets), [], threading.Event()

    def run(self) -> None:
        while self.targets and not self.stop.is_set():
            for addr, keys in self.client.processing().items():
                for key in map(str, keys):
                    hit = next((t for t in self.targets if key.endswith(f"-{t[1]}-{t[0]}")), None)
                    if hit is None:
                        continue
                    time.sleep(0.3)  # let it get going: the kill lands mid-photo
                    pid = self.client.run(os.getpid, workers=[addr])[addr]
                    os.kill(pid, signal.SIGKILL)
                    self.targets.remove(hit)
                    self.killed.append((hit, pid))
            time.sleep(0.05)


def test_killed_workers_lose_nothing_and_write_nothing_twice(cluster, scenes, tmp_path):
    _wait_idle(cluster)
    out = tmp_path / "out"
    # scene 1 loses its worker once (retried, then fine); scene 4 twice (reported).
    killer = Killer(cluster, [("scene_000001", 1), ("scene_000004", 1), ("scene_000004", 2)])
    killer.start()
    try:
        result = run_batch(
            [scenes], out, scheduler=cluster.scheduler.address, progress=False, options=batch_mod.RunOptions(fov_deg=40)
        )
    finally:
        killer.stop.set()
        killer.join()
    assert [t for t, _ in killer.killed] == [("scene_000001", 1), ("scene_000004", 1), ("scene_000004", 2)], (
        killer.killed
    )
    recs = _one_line_each(out, SCENES)
    by_name = {Path(k).parent.name: r for k, r in recs.items()}
    assert by_name["scene_000001"]["status"] == "ok" and by_name["scene_000001"]["attempts"] == 2
    assert by_name["scene_000004"] | {"input": ""} == {
        "input": "",
        "masks": str(scenes / "scene_000004" / "masks"),
        "box": None,
        "out": None,
        "attempts": 2,
        "status": "error",
        "message": "the worker died while running it, twice",
        "parts": 0,
        "seconds": None,
        "rss_mb": None,
    }
    assert all(r["status"] == "ok" for n, r in by_name.items() if n != "scene_000004")
    assert result.records == sorted(recs.values(), key=lambda r: r["input"])
    # Every complete photo once, in its own folder; no staging folder of a dead worker left.
    assert _folders(out) == sorted(n for n in by_name if n != "scene_000004")
    assert sorted(p.name for p in out.iterdir() if not p.is_dir()) == [".autosweep-batch.lock", REPORT]
    for n in _folders(out):
        assert json.loads((out / n / DONE).read_text()) == by_name[n]


def test_interrupted_batch_resumes_where_it_stopped(cluster, scenes, tmp_path):
    _wait_idle(cluster)
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "autosweep_cad",
        "batch",
        str(scenes),
        "-o",
        str(out),
        "--scheduler",
        cluster.scheduler.address,
        "-q",
        *RUN_ARGS,
    ]
    # A shell that starts the test run in the background (`cmd &`) leaves SIGINT ignored,
    # and the child would inherit that; give it the default, as a terminal's Ctrl-C has.
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while not (out / REPORT).exists() or len((out / REPORT).read_text().splitlines()) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "error: interrupted", err
    first = _lines(out)
    assert 2 <= len(first) < SCENES, "interrupted mid-batch"
    _wait_idle(cluster)  # photos the cluster was still running when the driver stopped

    stamps = {n: (out / n / DONE).stat().st_mtime_ns for n in _folders(out) if (out / n / DONE).exists()}
    assert (
        main(
            [
                "batch",
                str(scenes),
                "-o",
                str(out),
                "--scheduler",
                cluster.scheduler.address,
                "--resume",
                "-q",
                *RUN_ARGS,
            ]
        )
        == 0
    )
    recs = _one_line_each(out, SCENES)
    assert all(r["status"] == "ok" for r in recs.values())
    assert _folders(out) == [f"scene_{i:06d}" for i in range(SCENES)]
    assert {n: (out / n / DONE).stat().st_mtime_ns for n in stamps} == stamps, "complete photos are not run again"
