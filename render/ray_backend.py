"""The Ray backend of ``stereohead render``: shards as Ray tasks over a cluster's CPUs.

Ray (``pip install stereohead[ray]``) does the scheduling, the placement and the
retries; this module only says what a task is. Each shard is one task that asks
for ``threads`` CPUs and renders with that many Dr.Jit threads. Ray keeps its
worker processes between tasks, and each process keeps its loaded Mitsuba
scenes, compiled kernels and built heads in :mod:`stereohead.render.shard`'s
worker, so only a process's first shard pays for loading them.

The output folder is the only state. A task writes its shard file atomically
into the folder (which every node must see at the same path: a shared file
system) and returns the shard's checksum; the driver alone records it in the
manifest, exactly as the local backend's main process does. So:

* a worker killed mid-shard leaves no shard file, or the previous whole one;
  Ray runs the task again (``max_retries``), and the shard, a pure function of
  its sample range, comes out byte for byte as it would have;
* a killed driver takes its tasks with it; rerunning the command resumes from
  the manifest like the local backend (a shard written but not yet recorded is
  rendered again, to the same bytes);
* the bytes equal the local backend's for the same settings and seed, because
  the same code renders every sample from ``(settings, seed, i)`` alone.

Before its first shard a worker process checks that it sees the dataset folder
and that its package versions (Python, numpy, zlib, Mitsuba, Dr.Jit) are those
of the manifest, since other versions could change the bytes.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from pathlib import Path
from typing import Callable

from stereohead.data.renders import package_versions, read_manifest
from stereohead.data.storage import MANIFEST_NAME
from stereohead.errors import UserError
from stereohead.render import shard
from stereohead.render.config import RenderConfig

__all__ = ["RAY_HINT", "MAX_RETRIES", "import_ray", "render_on_ray", "ray_threads"]

RAY_HINT = "the Ray backend needs Ray: pip install 'stereohead[ray]'"
#: Times Ray reruns a shard whose worker process or node died.
MAX_RETRIES = 3
#: Object store of a local instance: tasks return only small dicts, so the minimum is plenty.
_LOCAL_OBJECT_STORE_BYTES = 80 * 1024 * 1024

_checked: set[str] = set()  # dataset folders this worker process has checked


def import_ray():
    """The ``ray`` module, or a ValueError saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise UserError(f"{RAY_HINT} ({exc})") from None
    return ray


def ray_threads(config: RenderConfig) -> int:
    """Dr.Jit threads (and Ray CPUs) per shard task: ``config.threads``, else 1.

    One thread per task lets Ray fill every core of every node with its own task,
    whatever the nodes' core counts; on the 2-core machine tasks of one thread
    rendered faster than tasks of two (docs/benchmarks.md, "Rendering at scale").
    """
    return config.threads or 1


def _check_node(config: RenderConfig) -> None:
    """ValueError unless this process sees the dataset and has the manifest's package versions."""
    root = Path(config.out)
    if str(root) in _checked:
        return
    host = socket.gethostname()
    if not (root / MANIFEST_NAME).is_file():
        raise UserError(f"node {host} does not see the dataset folder {root}; the Ray backend needs the "
                         "output folder on a file system shared by every node, mounted at the same path")
    recorded, here = read_manifest(root)["versions"], package_versions()
    if recorded != here:
        diff = ", ".join(f"{k} {recorded.get(k)} vs {here.get(k)}" for k in sorted(set(recorded) | set(here))
                         if recorded.get(k) != here.get(k))
        raise UserError(f"node {host} has other package versions than the dataset ({diff}); they could change "
                         "the rendered bytes: install the same versions on every node")
    _checked.add(str(root))


def render_shard_task(config: RenderConfig, threads: int, task: tuple[int, int, int]) -> shard.ShardResult:
    """Body of one Ray task: render shard ``task = (index, start, stop)`` and write it into ``config.out``.

    Returns the local backend's ``(shard info, seconds in mi.render, seconds in the loop)``.
    """
    _check_node(config)
    if shard.process_config() != config:
        shard.init_process(config, threads)  # once per worker process (and dataset)
    return shard.render_shard(task)


def _start(ray, address: str | None) -> bool:
    """Join the cluster at ``address`` or start a local instance; whether this call started Ray."""
    if ray.is_initialized():
        return False
    common = dict(logging_level=logging.WARNING, log_to_driver=False)
    if address:
        try:
            ray.init(address=address, **common)
        except ConnectionError as exc:
            raise UserError(f"cannot reach a Ray cluster at {address!r}: {exc}") from None
    else:
        # "local": a new instance of this machine's cores, never a cluster that RAY_ADDRESS or `ray start` left
        ray.init(address="local", num_cpus=os.cpu_count() or 1, include_dashboard=False,
                 object_store_memory=_LOCAL_OBJECT_STORE_BYTES, **common)
    return True


def render_on_ray(config: RenderConfig, pending: list[tuple[int, int, int]],
                  record: Callable[[tuple[dict, float, float]], None]) -> dict:
    """Render the ``pending`` shards as Ray tasks, passing each result to ``record`` as it arrives.

    Parameters
    ----------
    config : RenderConfig
        With the variant resolved; ``config.address`` names the cluster (None: a local instance).
    pending : list of (index, start, stop)
    record : callable
        The runner's recorder (writes the manifest entry, moves the progress bar).

    Returns
    -------
    dict
        ``cluster_seconds`` (starting or joining Ray) and ``ray_cpus`` (the cluster's CPUs).
    """
    ray = import_ray()
    config = config.replace(out=str(Path(config.out).resolve()))  # every node resolves the same path
    threads = ray_threads(config)
    t0 = time.perf_counter()
    started = _start(ray, config.address)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < threads:
            raise UserError(f"each shard task asks for {threads} CPUs (--threads) but the Ray cluster has {cpus}")
        cluster_seconds = time.perf_counter() - t0
        remote = ray.remote(num_cpus=threads, max_retries=MAX_RETRIES)(render_shard_task)
        refs = {remote.remote(config, threads, task): task for task in pending}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                index = refs.pop(ref)[0]
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the task raised: deterministic, not retried
                    cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                    if isinstance(cause, UserError):  # bad input found on a node: one line, as at home
                        raise UserError(str(cause)) from None
                    raise RuntimeError(f"shard {index} failed on the Ray cluster: {cause!r}") from exc
                except ray.exceptions.RayError as exc:  # worker or node died more than MAX_RETRIES times
                    raise RuntimeError(f"shard {index} could not be rendered: {exc}; the shards already recorded "
                                       "are kept, rerun the command to resume") from exc
                record(result)
    finally:
        if started:
            ray.shutdown()  # also ends this driver's tasks still queued or running
    return {"cluster_seconds": cluster_seconds, "ray_cpus": cpus}
