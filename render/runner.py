"""Rendering a dataset: shards over worker processes, resumable, with a progress bar.

Each shard is rendered by one worker and written atomically; the main process
records it in the manifest. Killing the run at any moment loses at most the
shards in flight; rerunning the same command renders only what is missing,
and since sample i depends only on (settings, seed, i) and the code, whose
digest the manifest records (:func:`render_code_version`), the result is
byte-identical to an uninterrupted run.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import sys
from functools import lru_cache
from pathlib import Path

from stereohead.data.files import MANIFEST_NAME
from stereohead.data.renders import DatasetWriter, read_manifest
from stereohead.heads.assemble import LANDMARK_NAMES
from stereohead.heads.cache import head_model_version
from stereohead.render.config import RenderConfig
from stereohead.render.mitsuba_env import choose_variant
from stereohead.render.sensor import SensorModel
from stereohead.render.shard import ShardResult, init_process, render_shard

#: The manifest entry (in ``extra_meta``) of :func:`render_code_version`.
RENDER_CODE_KEY = "render_code"
#: Modules of the scene and render packages that do not shape a sample (other commands' code).
_NOT_SHAPING = frozenset({"bench.py", "preview.py"})


@lru_cache(maxsize=1)
def render_code_version() -> str:
    """Digest (16 hex digits) of the code that shapes a rendered sample.

    The heads' (:func:`~stereohead.heads.cache.head_model_version`, with the packages that shape
    them) and the source and data files of ``stereohead.scenes`` and ``stereohead.render``. The
    package's version number does not move with every change of a working tree, and a resumed
    dataset must be made by the code that began it (sample i is the same whenever it is rendered).
    """
    import stereohead.render
    import stereohead.scenes

    h = hashlib.sha256(head_model_version().encode() + b"\0")
    for package in (stereohead.scenes, stereohead.render):
        folder = Path(package.__file__).resolve().parent
        for path in sorted(p for p in folder.iterdir() if p.suffix in (".py", ".toml") and p.name not in _NOT_SHAPING):
            h.update(f"{package.__name__}/{path.name}".encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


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
    recorded = read_manifest(config.out) if (Path(config.out) / MANIFEST_NAME).is_file() else None
    if config.window is not None and recorded is not None:
        window = recorded.get("window")
        if window is not None and "lead" not in window:  # windows holding the search range (the earlier ones)
            config = config.replace(window_lead="search")
    extra = {"landmark_names": list(LANDMARK_NAMES), "sensor": SensorModel().to_dict(),
             RENDER_CODE_KEY: render_code_version()}
    if recorded is not None and RENDER_CODE_KEY not in recorded.get("extra_meta", {}):
        # begun before the code was recorded: resumed as then, unchecked
        del extra[RENDER_CODE_KEY]
    camera = config.camera_model()
    if camera is not None:  # the ranges drawn from, defaults included (each sample's meta["camera"]: its draw)
        extra["camera_model"] = camera.to_dict()
    writer = DatasetWriter(
        config.out, config.settings(), config.rig(), config.n, config.shard_size,
        extra_meta=extra,
        window=None if config.window is None else config.window_plan().to_dict(),
    )
    pending = writer.pending_shards()
    todo = sum(stop - start for _, start, stop in pending)
    stats = {"path": str(config.out), "rendered": 0, "skipped": config.n - todo, "render_seconds": 0.0,
             "loop_seconds": 0.0}
    bar = tqdm(total=config.n, initial=config.n - todo, unit="pair", desc="render", disable=not progress,
               dynamic_ncols=True, file=sys.stderr)

    def record(result: ShardResult, counted: bool = False) -> None:
        info, render_s, total_s = result.info, result.render_seconds, result.total_seconds
        writer.record_shard(info)
        n = info["stop"] - info["start"]
        stats["rendered"] += n
        stats["render_seconds"] += render_s
        stats["loop_seconds"] += total_s
        if not counted:
            bar.update(n)

    try:
        if config.backend == "ray" and pending:
            from stereohead.render.ray_backend import render_on_ray

            stats.update(render_on_ray(config, pending, record))
        elif len(pending) == 1 or (pending and config.workers == 1):
            init_process(config, threads=worker_threads(config, 1))
            for task in pending:  # in-process: the bar moves with every sample
                record(render_shard(task, on_sample=lambda: bar.update(1)), counted=True)
        elif pending:
            # spawn: Dr.Jit's thread pool and JIT state do not survive fork.
            ctx = mp.get_context("spawn")
            with ctx.Pool(config.workers, initializer=init_process,
                          initargs=(config, worker_threads(config, config.workers))) as pool:
                for result in pool.imap_unordered(render_shard, pending):
                    record(result)
    except KeyboardInterrupt:
        bar.close()
        print(f"\ninterrupted: {stats['rendered'] + stats['skipped']} of {config.n} samples are saved in {config.out}; "
              "rerun the same command to resume", file=sys.stderr)
        raise
    bar.close()
    writer.finish()
    return stats
