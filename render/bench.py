"""``stereohead bench render``: throughput of each render backend and worker split this machine can run.

Each configuration renders the same small dataset into its own scratch folder,
in a fresh process (so no configuration inherits another's loaded scenes, Dr.Jit
thread pool or memory), while this process samples the resident memory of that
process and all its descendants (worker processes, Ray's raylet and workers).
The built heads are put in the disk cache first, so no configuration pays for
building them and all pay for loading scenes and compiling kernels, as a real
short run does.

Figures per configuration (one dict each, also the ``--json`` objects):

``backend``, ``workers``, ``threads``
    ``local`` with W worker processes of T Dr.Jit threads, or ``ray`` with shard
    tasks of T threads on a local Ray instance of all cores.
``pairs_per_s``
    Pairs over the wall time of the whole ``render_dataset`` call (start-up,
    rendering, shard writing; for Ray also starting the instance).
``pairs_per_s_rendering``
    The same without the seconds spent starting or joining Ray (= ``pairs_per_s`` locally).
``render_share``
    Seconds inside ``mi.render`` summed over the workers, over the wall time
    times the number of workers rendering at once: how much of the machine's
    worker time went to path tracing itself.
``peak_rss_mib``
    Largest sum of the resident set sizes of the process tree (shared pages
    count once per process, so this is an upper bound).
``bytes_per_pair``
    Shard bytes in the dataset over the pairs.
``projected_50k_h``
    Hours for ``--n 50000`` at ``pairs_per_s_rendering``.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .config import RenderConfig

__all__ = ["BenchCase", "default_cases", "parse_cases", "bench_render", "format_table"]

PAGE_BYTES = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


@dataclass(frozen=True)
class BenchCase:
    """One configuration to measure: a backend, its worker processes (local) and threads per worker."""

    backend: str
    workers: int
    threads: int

    @property
    def name(self) -> str:
        return f"{self.backend}-{self.workers}x{self.threads}" if self.backend == "local" else f"ray-{self.threads}t"


def default_cases(cores: int | None = None, ray: bool = True) -> list[BenchCase]:
    """Every local split ``workers x threads == cores``, and Ray with 1-thread tasks (if ``ray``)."""
    cores = cores or os.cpu_count() or 1
    cases = [BenchCase("local", w, cores // w) for w in range(1, cores + 1) if cores % w == 0]
    if ray:
        cases.append(BenchCase("ray", cores, 1))
    return cases


def parse_cases(text: str, cores: int | None = None) -> list[BenchCase]:
    """``"1x2,2x1,ray1"``: local splits WORKERSxTHREADS and Ray cases rayT (T threads per task)."""
    cores = cores or os.cpu_count() or 1
    cases = []
    for item in (t.strip().lower() for t in text.split(",") if t.strip()):
        try:
            if item.startswith("ray"):
                threads = int(item[3:] or 1)
                cases.append(BenchCase("ray", max(1, cores // threads), threads))
            else:
                w, t = item.split("x")
                cases.append(BenchCase("local", int(w), int(t)))
        except ValueError:
            raise ValueError(f"bad configuration {item!r}: expected WORKERSxTHREADS such as 2x1, or rayT such as ray1") from None
        if cases[-1].workers < 1 or cases[-1].threads < 1:
            raise ValueError(f"bad configuration {item!r}: workers and threads must be >= 1")
    if not cases:
        raise ValueError("no configuration to measure")
    return cases


# --------------------------------------------------------------------------- memory of a process tree


def _children_table() -> dict[int, list[int]]:
    table: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            table.setdefault(ppid, []).append(int(entry))
    return table


def tree_rss_bytes(pid: int) -> int:
    """Sum of the resident set sizes of ``pid`` and all its descendants (0 once it is gone)."""
    table, total, todo = _children_table(), 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/statm") as f:
                total += int(f.read().split()[1]) * PAGE_BYTES
        except (OSError, IndexError, ValueError):
            pass
        todo.extend(table.get(p, ()))
    return total


class _PeakSampler(threading.Thread):
    def __init__(self, pid: int, every_s: float = 0.25):
        super().__init__(daemon=True)
        self.pid, self.every_s, self.peak, self._done = pid, every_s, 0, threading.Event()

    def run(self) -> None:
        while not self._done.is_set():
            self.peak = max(self.peak, tree_rss_bytes(self.pid))
            self._done.wait(self.every_s)

    def stop(self) -> int:
        self._done.set()
        self.join()
        return self.peak


# --------------------------------------------------------------------------- one measurement


def _run_case(config: RenderConfig, queue) -> None:
    """Child process: render ``config`` and send back the stats and wall seconds (or the error)."""
    try:
        from .runner import render_dataset

        t0 = time.perf_counter()
        stats = render_dataset(config, progress=False)
        queue.put(("ok", {**stats, "wall_seconds": time.perf_counter() - t0}))
    except BaseException as exc:  # reported by the parent, which names the configuration
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def _measure(case: BenchCase, config: RenderConfig) -> dict:
    ctx = mp.get_context("spawn")  # a fresh interpreter: nothing loaded, Dr.Jit's pool untouched
    queue = ctx.Queue()
    child = ctx.Process(target=_run_case, args=(config, queue))
    child.start()
    sampler = _PeakSampler(child.pid)
    sampler.start()
    try:
        status, payload = queue.get()
    finally:
        child.join()
        peak = sampler.stop()
    if status != "ok":
        raise RuntimeError(f"{case.name}: {payload}")
    manifest = json.loads((Path(config.out) / "manifest.json").read_text())
    n = payload["rendered"]
    wall = payload["wall_seconds"]
    rendering = wall - payload.get("cluster_seconds", 0.0)
    slots = case.workers if case.backend == "local" else max(1, payload.get("ray_cpus", 1) // case.threads)
    slots = min(slots, len(manifest["shards"]))  # more workers than shards cannot all render
    rate = n / rendering
    return {
        "backend": case.backend, "name": case.name, "workers": case.workers, "threads": case.threads,
        "pairs": n, "wall_s": round(wall, 2), "cluster_start_s": round(payload.get("cluster_seconds", 0.0), 2),
        "pairs_per_s": round(n / wall, 3), "pairs_per_s_rendering": round(rate, 3),
        "render_share": round(payload["render_seconds"] / (wall * slots), 3),
        "peak_rss_mib": round(peak / 2**20, 1),
        "bytes_per_pair": round(sum(r["bytes"] for r in manifest["shards"].values()) / n),
        "projected_50k_h": round(50000 / rate / 3600, 2),
    }


def bench_render(config: RenderConfig, cases: list[BenchCase], scratch: str | os.PathLike | None = None,
                 keep: bool = False, progress=None) -> list[dict]:
    """Measure each of ``cases`` on the dataset ``config`` describes (its ``n``, resolution, spp, ...).

    Parameters
    ----------
    config : RenderConfig
        The data to render; ``out``, ``backend``, ``workers`` and ``threads`` are set per case.
    cases : list of BenchCase
    scratch : path-like, optional
        Folder for the datasets (default: a temporary folder).
    keep : bool
        Keep the datasets (default: deleted after measuring).
    progress : callable, optional
        Called with each result dict as it is measured.

    Returns
    -------
    list of dict
        One per case, see the module docstring.
    """
    from ..heads.cache import cached_head

    root = Path(scratch) if scratch else Path(tempfile.mkdtemp(prefix="stereohead-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    for name in (c.name for c in cases):
        if (root / name).exists():
            raise ValueError(f"{root / name} exists; give an empty --out folder so every case renders from scratch")
    for identity in range(*config.identities):  # into the disk cache, so no case pays for building heads
        cached_head(identity, config.head_detail)
    results = []
    try:
        for case in cases:
            if case.backend == "ray":
                from .ray_backend import import_ray

                import_ray()  # a clear error before any work
            run = config.replace(out=str(root / case.name), backend=case.backend, workers=case.workers,
                                 threads=case.threads, address=None)
            results.append(_measure(case, run))
            if progress is not None:
                progress(results[-1])
    finally:
        if not keep and not scratch:
            shutil.rmtree(root, ignore_errors=True)
    return results


COLUMNS = (("name", "configuration", "{}"), ("pairs_per_s", "pairs/s", "{:.2f}"),
           ("pairs_per_s_rendering", "pairs/s excl. cluster start", "{:.2f}"),
           ("render_share", "share in mi.render", "{:.1%}"), ("peak_rss_mib", "peak RSS MiB", "{:.0f}"),
           ("bytes_per_pair", "bytes/pair", "{:,}"), ("projected_50k_h", "50k pairs h", "{:.2f}"))


def format_table(results: list[dict]) -> str:
    """A plain-text table of ``bench_render``'s results, one row per configuration."""
    head = [title for _, title, _ in COLUMNS]
    rows = [[fmt.format(r[key]) for key, _, fmt in COLUMNS] for r in results]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))) for row in rows]
    return "\n".join(lines)
