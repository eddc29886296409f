"""The Ray backend on a real local Ray cluster: same bytes as the local backend, killed worker, killed driver."""

import hashlib
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")  # a dependency of ray

from stereohead.data.renders import open_dataset  # noqa: E402
from stereohead.render.config import load_config  # noqa: E402
from stereohead.render.runner import render_dataset  # noqa: E402

TINY = dict(resolution="64x48", spp=4, head_detail="test", shard_size=2)
N = 8
TASK_TITLE = "render_shard_task"  # Ray names a worker process after the task it runs


def _shards(path: Path) -> dict:
    """Shard file name -> SHA-256 of the file, and the manifest's record of it."""
    manifest = json.loads((path / "manifest.json").read_text())
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((path / "shards").glob("*.npz"))}
    recorded = {Path(r["file"]).name: r["sha256"] for r in manifest["shards"].values()}
    assert files == recorded, "every shard file is the one the manifest records"
    return recorded


@pytest.fixture(scope="module")
def cluster():
    """A local Ray cluster on this machine's cores, shared by the tests of this module."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=80 * 1024 * 1024,
             logging_level=logging.WARNING, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_reference(tmp_path_factory, mi):
    out = tmp_path_factory.mktemp("ray-ref") / "local"
    render_dataset(load_config(n=N, out=str(out), **TINY), progress=False)
    return out


def test_killed_driver_resumes_to_the_same_bytes(local_reference, tmp_path):
    # first in the module: its driver starts its own local instance, before the shared cluster exists
    out = tmp_path / "killed-driver"
    cmd = [sys.executable, "-m", "stereohead.cli", "render", "--n", str(N), "--out", str(out), "--quiet",
           "--backend", "ray", "--resolution", "64x48", "--spp", "4", "--head-detail", "test", "--shard-size", "2"]
    # its own session, so that the kill reaches the Ray processes this driver started too
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    manifest = out / "manifest.json"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:  # kill -9 as soon as the first shard is recorded
        try:
            if json.loads(manifest.read_text()).get("shards"):
                break
        except (OSError, json.JSONDecodeError):
            pass
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    recorded = json.loads(manifest.read_text())["shards"]
    assert 0 < len(recorded) < N // 2, "killed mid-run"
    rerun = subprocess.run(cmd, capture_output=True, text=True, start_new_session=True)
    assert rerun.returncode == 0, rerun.stderr
    assert _shards(out) == _shards(local_reference)


def test_ray_backend_writes_the_local_backends_bytes(cluster, local_reference, tmp_path):
    out = tmp_path / "ray"
    stats = render_dataset(load_config(n=N, out=str(out), backend="ray", **TINY), progress=False)
    assert stats["rendered"] == N and stats["ray_cpus"] == 2
    assert _shards(out) == _shards(local_reference)
    ds = open_dataset(out)
    assert ds.complete and len(ds) == N
    np.testing.assert_array_equal(ds[N - 1].left, open_dataset(local_reference)[N - 1].left)


def _task_processes() -> list:
    found = []
    for p in psutil.process_iter(["pid", "cmdline"]):
        if any(TASK_TITLE in part for part in (p.info["cmdline"] or [])):
            found.append(p)
    return found


def test_worker_killed_mid_shard_has_its_shard_rendered_again(cluster, local_reference, tmp_path):
    out = tmp_path / "killed-worker"
    config = load_config(n=N, out=str(out), backend="ray", **TINY)
    result: dict = {}
    run = threading.Thread(target=lambda: result.update(render_dataset(config, progress=False)))
    run.start()
    killed = None
    deadline = time.time() + 60
    while killed is None and time.time() < deadline and run.is_alive():
        busy = _task_processes()  # a process running a shard task: kill it before the shard is written
        if busy:
            killed = busy[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.02)
    run.join(timeout=180)
    assert killed is not None, "a worker was killed while it rendered a shard"
    assert not run.is_alive() and result.get("rendered") == N
    assert _shards(out) == _shards(local_reference), "the shard is rendered again, to the same bytes"
    indices = np.concatenate([open_dataset(out).shard_arrays(k)["index"] for k in range(N // 2)])
    assert indices.tolist() == list(range(N)), "no sample missing or doubled"


def test_ray_flags_are_checked(tmp_path, capsys):
    from stereohead.cli import main

    assert main(["render", "--n", "2", "--out", str(tmp_path / "x"), "--address", "auto", "--quiet"]) == 2
    assert "--backend ray" in capsys.readouterr().err
    assert main(["render", "--n", "2", "--out", str(tmp_path / "y"), "--backend", "spark", "--quiet"]) == 2
    assert "spark" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
