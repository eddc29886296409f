"""Rendering a dataset: shards over worker processes, resumable, with a progress bar.

Each shard is rendered by one worker and written atomically; the main process
records it in the manifest. Killing the run at any moment loses at most the
shards in flight; rerunning the same command renders only what is missing,
and since sample i depends only on (settings, seed, i) the result is
byte-identical to an uninterrupted run.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

from .config import RenderConfig
from .dataset import DatasetWriter, write_shard
from .mitsuba_env import choose_variant, load_mitsuba
from .recipe import sample_spec
from .sensor import SensorModel
from .worker import LANDMARK_NAMES, Worker

_worker: Worker | None = None


def resolved_config(config: RenderConfig) -> RenderConfig:
    """``config`` with the Mitsuba variant made explicit (it changes the pixels, so the manifest records it)."""
    return config.replace(variant=choose_variant(config.variant, config.spectral))


def worker_threads(config: RenderConfig, workers: int) -> int:
    """Dr.Jit threads of each of ``workers`` processes: ``config.threads``, else the cores shared out.

    Sharing the cores out keeps them busy without oversubscribing them (more
    threads than cores only adds switching); ``docs/benchmarks.md`` measures the
    splits of a 2-core machine.
    """
    return config.threads or max(1, (os.cpu_count() or 1) // workers)


def _init_worker(config: RenderConfig, threads: int) -> None:
    global _worker
    mi = load_mitsuba(config.variant)
    import drjit as dr

    # Only when it changes: resizing Dr.Jit's pool in a process that has rendered before made the
    # next renders differ in the last bits (seen with drjit 1.5.0), and would break byte-identical resumes.
    if dr.thread_count() != threads:
        dr.set_thread_count(threads)
    _worker = Worker(config, mi)


def _render_shard(task: tuple[int, int, int], on_sample=None) -> tuple[dict, float, float]:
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
    return info, _worker.timing.render - before, time.perf_counter() - t0


def render_dataset(config: RenderConfig, progress: bool = True) -> dict:
    """Render (or resume rendering) the dataset that ``config`` describes into ``config.out``.

    Returns
    -------
    dict
        ``{'path', 'rendered', 'skipped', 'render_seconds', 'loop_seconds'}``: samples rendered by
        this call, samples already present, and the seconds spent inside ``mi.render`` and in the
        whole loop (scene updates, rendering, ground truth, sensor model, shard writing), summed over workers.
        The Ray backend adds ``cluster_seconds`` (starting or joining the cluster) and ``ray_cpus``.
    """
    from tqdm import tqdm

    config = resolved_config(config)
    writer = DatasetWriter(
        config.out, config.settings(), config.rig(), config.n, config.shard_size,
        extra_meta={"landmark_names": list(LANDMARK_NAMES), "sensor": SensorModel().to_dict()},
    )
    pending = writer.pending_shards()
    todo = sum(stop - start for _, start, stop in pending)
    stats = {"path": str(config.out), "rendered": 0, "skipped": config.n - todo, "render_seconds": 0.0, "loop_seconds": 0.0}
    bar = tqdm(total=config.n, initial=config.n - todo, unit="pair", desc="render", disable=not progress,
               dynamic_ncols=True, file=sys.stderr)

    def record(result, counted: bool = False) -> None:
        info, render_s, total_s = result
        writer.record_shard(info)
        n = info["stop"] - info["start"]
        stats["rendered"] += n
        stats["render_seconds"] += render_s
        stats["loop_seconds"] += total_s
        if not counted:
            bar.update(n)

    try:
        if config.backend == "ray" and pending:
            from .ray_backend import render_on_ray

            stats.update(render_on_ray(config, pending, record))
        elif len(pending) == 1 or (pending and config.workers == 1):
            _init_worker(config, threads=worker_threads(config, 1))
            for task in pending:  # in-process: the bar moves with every sample
                record(_render_shard(task, on_sample=lambda: bar.update(1)), counted=True)
        elif pending:
            # spawn: Dr.Jit's thread pool and JIT state do not survive fork.
            ctx = mp.get_context("spawn")
            with ctx.Pool(config.workers, initializer=_init_worker,
                          initargs=(config, worker_threads(config, config.workers))) as pool:
                for result in pool.imap_unordered(_render_shard, pending):
                    record(result)
    except KeyboardInterrupt:
        bar.close()
        print(f"\ninterrupted: {stats['rendered'] + stats['skipped']} of {config.n} samples are saved in {config.out}; "
              "rerun the same command to resume", file=sys.stderr)
        raise
    bar.close()
    writer.finish()
    return stats
