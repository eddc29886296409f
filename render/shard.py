"""One render process's state: its :class:`~stereohead.render.worker.Worker`, set up once, and a shard at a time.

The local backend's worker processes and Ray's tasks both render through these two
functions, so a process keeps its loaded scenes, compiled kernels and built heads
from one shard to the next.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from stereohead.data.renders import write_shard
from stereohead.render.config import RenderConfig
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.worker import Worker

__all__ = ["ShardResult", "init_process", "render_shard", "process_config"]

_worker: Worker | None = None


@dataclass(frozen=True)
class ShardResult:
    """What rendering one shard gives the run that records it.

    Attributes
    ----------
    info : dict
        The shard entry for the manifest (index, start, stop, file, sha256, bytes).
    render_seconds : float
        Time spent inside ``mi.render``.
    total_seconds : float
        Wall time of the whole shard (layout, rendering, sensor, writing).
    """

    info: dict
    render_seconds: float
    total_seconds: float


def process_config() -> RenderConfig | None:
    """The config this process's worker was set up for (None: not set up)."""
    return None if _worker is None else _worker.config


def init_process(config: RenderConfig, threads: int) -> None:
    """Set up this process's :class:`Worker` for ``config`` with ``threads`` Dr.Jit threads."""
    global _worker
    mi = load_mitsuba(config.variant)
    import drjit as dr

    # Only when it changes: resizing Dr.Jit's pool in a process that has rendered before made the
    # next renders differ in the last bits (seen with drjit 1.5.0), and would break byte-identical resumes.
    if dr.thread_count() != threads:
        dr.set_thread_count(threads)
    _worker = Worker(config, mi)


def render_shard(task: tuple[int, int, int], on_sample=None) -> ShardResult:
    """Render and write shard ``task = (index, start, stop)`` with this process's worker."""
    index, start, stop = task
    assert _worker is not None
    t0 = time.perf_counter()
    before = _worker.timing.render
    samples = []
    for i in range(start, stop):
        samples.append(_worker.render_sample(sample_spec(_worker.config, i)))
        if on_sample is not None:
            on_sample()
    info = write_shard(_worker.config.out, index, start, stop, samples)
    return ShardResult(info, _worker.timing.render - before, time.perf_counter() - t0)
