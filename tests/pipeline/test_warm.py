"""Warm batch workers: a worker has imported the CAD kernel and run a photo's code paths
before it takes its first photo (autosweep_cad/pipeline/warm.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("distributed")


def test_warm_up_models_its_drawn_cylinder_and_imports_what_a_photo_needs():
    # In a fresh process: the warm-up's own run must succeed (else it warms less than a
    # photo would), and leave the kernel and the lazily imported libraries in place,
    # without torch when no photo lacks masks.
    code = (
        "import json, sys\n"
        "from autosweep_cad.pipeline.warm import warm_up\n"
        "report = warm_up()\n"
        "mods = ('build123d', 'cv2', 'jsonschema', 'skimage.morphology', 'torch')\n"
        "print(json.dumps({'report': report, 'loaded': {m: m in sys.modules for m in mods}}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "masks_run" not in got["report"], got["report"]
    assert got["loaded"] == {
        "build123d": True,
        "cv2": True,
        "jsonschema": True,
        "skimage.morphology": True,
        "torch": False,
    }


def test_a_local_clusters_workers_are_warm_when_they_register():
    from autosweep_cad.pipeline.batch import _local_cluster

    cluster, client = _local_cluster(1, False)
    try:
        # The plugin ran before the worker registered: nothing is waited for here.
        seen = client.run(lambda dask_worker: ("build123d" in sys.modules, dask_worker.autosweep_warm_up))
        ((kernel, report),) = seen.values()
        assert kernel and "masks_run" not in report and report["masks_s"] > 0
    finally:
        client.close()
        cluster.close()


def test_a_batch_leaves_dasks_configuration_whole():
    # In a fresh process, the batch's Dask settings are undone when its client closes,
    # and distributed's own defaults must survive that (a second batch in one process,
    # as bench/bench_batch.py runs, needs them).
    code = (
        "from autosweep_cad.pipeline.batch import _client\n"
        "with _client(1, None, False, early=False):\n"
        "    pass\n"
        "import dask\n"
        "print(dask.config.get('distributed.comm.require-encryption'), dask.config.get('distributed.scheduler.allowed-failures'))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["None", "3"]  # the defaults, and the batch's 0 undone
