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
    tasks of T threads on a local Ray instance of all cores; a name ending in
    ``+head`` renders head windows (``--window head``) instead of full frames.
``pairs_per_s``
    Pairs over the wall time of the whole ``render_dataset`` call (start-up,
    rendering, shard writing; for Ray also starting the instance).
``pairs_per_s_rendering``
    The same without the seconds spent starting or joining Ray (= ``pairs_per_s`` locally).
``render_share``
    Seconds inside ``mi.render`` summed over the workers, over the wall time
    times the number of workers rendering at once: how much of the machine's
    worker time went to path tracing itself.
``cpu_s``, ``pairs_per_cpu_s``
    CPU seconds (user + system) of the process tree, sampled like the memory,
    and pairs per CPU second: the efficiency of a configuration whatever else
    the machine runs (on C otherwise idle cores, ``pairs_per_s`` is at most C
    times it). On a shared machine compare configurations by this figure.
``peak_rss_mib``
    Largest sum of the resident set sizes of the process tree (shared pages
    count once per process, so this is an upper bound).
``bytes_per_pair``
    Shard bytes in the dataset over the pairs.
``data_sha256``
    SHA-256 over the shard checksums of the manifest: configurations that agree
    wrote byte-identical datasets.
``projected_50k_h``
    Hours for ``--n 50000`` at ``pairs_per_s_rendering``.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import shutil
import statistics
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from stereohead.data.files import MANIFEST_NAME
from stereohead.errors import UserError
from stereohead.render.config import RenderConfig

__all__ = ["BenchCase", "default_cases", "parse_cases", "bench_render", "format_table"]

PAGE_BYTES = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


@dataclass(frozen=True)
class BenchCase:
    """One configuration to measure: a backend, its worker processes (local) and threads per worker."""

    backend: str
    workers: int
    threads: int
    window: str | None = None  # RenderConfig.window: None full frames, "head" head windows

    @property
    def name(self) -> str:
        """Label: ``local-WxT`` (W workers of T threads) or ``ray-Tt`` (T threads per task), ``+head`` for windows."""
        base = f"{self.backend}-{self.workers}x{self.threads}" if self.backend == "local" else f"ray-{self.threads}t"
        return base if self.window is None else f"{base}+{self.window}"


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
            raise UserError(f"bad configuration {item!r}: "
                             "expected WORKERSxTHREADS such as 2x1, or rayT such as ray1") from None
        if cases[-1].workers < 1 or cases[-1].threads < 1:
            raise UserError(f"bad configuration {item!r}: workers and threads must be >= 1")
    if not cases:
        raise UserError("no configuration to measure")
    return cases


# --------------------------------------------------------------------------- memory of a process tree


TICKS = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _proc_table() -> dict[int, tuple[int, float]]:
    """Pid -> (parent pid, CPU seconds used so far: user + system) of every process."""
    table: dict[int, tuple[int, float]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                table[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / TICKS)
            except (OSError, IndexError, ValueError):
                continue
    return table


def tree_usage(pid: int) -> tuple[int, dict[int, float]]:
    """Resident bytes summed over ``pid`` and its descendants, and each one's CPU seconds so far."""
    table = _proc_table()
    children: dict[int, list[int]] = {}
    for p, (parent, _) in table.items():
        children.setdefault(parent, []).append(p)
    rss, cpu, todo = 0, {}, [pid]
    while todo:
        p = todo.pop()
        if p in table:
            cpu[p] = table[p][1]
            try:
                with open(f"/proc/{p}/statm") as f:
                    rss += int(f.read().split()[1]) * PAGE_BYTES
            except (OSError, IndexError, ValueError):
                pass
        todo.extend(children.get(p, ()))
    return rss, cpu


class _PeakSampler(threading.Thread):
    """Samples a process tree: the peak of its summed RSS and the CPU seconds each member used."""

    def __init__(self, pid: int, every_s: float = 0.25):
        super().__init__(daemon=True)
        self.pid, self.every_s, self.peak, self._done = pid, every_s, 0, threading.Event()
        self.cpu: dict[int, float] = {}  # last seen per process (a process that ends keeps its last sample)

    def run(self) -> None:
        while not self._done.is_set():
            rss, cpu = tree_usage(self.pid)
            self.peak = max(self.peak, rss)
            self.cpu.update(cpu)
            self._done.wait(self.every_s)

    def stop(self) -> tuple[int, float]:
        self._done.set()
        self.join()
        return self.peak, sum(self.cpu.values())


# --------------------------------------------------------------------------- one measurement


def _run_case(config: RenderConfig, queue) -> None:
    """Child process: render ``config`` and send back the stats and wall seconds (or the error)."""
    try:
        from stereohead.render.runner import render_dataset

        t0 = time.perf_counter()
        stats = render_dataset(config, progress=False)
        queue.put(("ok", {**stats, "wall_seconds": time.perf_counter() - t0}))
    except BaseException as exc:  # reported by the parent, which names the configuration
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def _data_digest(manifest: dict) -> str:
    """SHA-256 over the manifest's shard checksums in shard order: equal digests, byte-identical shards."""
    shards = sorted(manifest["shards"].values(), key=lambda r: r["index"])
    return hashlib.sha256("\n".join(f"{r['index']}:{r['sha256']}" for r in shards).encode()).hexdigest()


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
        peak, cpu_s = sampler.stop()
    if status != "ok":
        raise RuntimeError(f"{case.name}: {payload}")
    manifest = json.loads((Path(config.out) / MANIFEST_NAME).read_text())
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
        "cpu_s": round(cpu_s, 1), "pairs_per_cpu_s": round(n / cpu_s, 4) if cpu_s else None,
        "bytes_per_pair": round(sum(r["bytes"] for r in manifest["shards"].values()) / n),
        "data_sha256": _data_digest(manifest),
        "projected_50k_h": round(50000 / rate / 3600, 2),
    }


def _combine(runs: list[dict]) -> dict:
    """One row for the repeated runs of a configuration: medians of the rates, the largest memory."""
    if len(runs) == 1:
        return {**runs[0], "runs_pairs_per_s": [runs[0]["pairs_per_s"]]}
    out = dict(runs[0])
    for key in ("wall_s", "cluster_start_s", "pairs_per_s", "pairs_per_s_rendering", "render_share", "cpu_s",
                "pairs_per_cpu_s"):
        out[key] = round(float(statistics.median(r[key] for r in runs)), 3)
    out["peak_rss_mib"] = max(r["peak_rss_mib"] for r in runs)
    out["projected_50k_h"] = round(50000 / out["pairs_per_s_rendering"] / 3600, 2)
    out["runs_pairs_per_s"] = [r["pairs_per_s"] for r in runs]
    out["runs_pairs_per_cpu_s"] = [r["pairs_per_cpu_s"] for r in runs]
    return out


def bench_render(config: RenderConfig, cases: list[BenchCase], scratch: str | os.PathLike | None = None,
                 keep: bool = False, progress=None, repeat: int = 1) -> list[dict]:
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
        Called with each run's result dict as it is measured.
    repeat : int
        Rounds over all cases (interleaved, so that a change of the machine's load
        falls on every case alike); each case's figures are the medians of its rounds.

    Returns
    -------
    list of dict
        One per case, see the module docstring; ``runs_pairs_per_s`` lists the rounds' rates.
    """
    from stereohead.heads.cache import cached_head

    if repeat < 1:
        raise UserError(f"repeat must be >= 1, got {repeat}")
    root = Path(scratch) if scratch else Path(tempfile.mkdtemp(prefix="stereohead-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    folders = {(c.name, r): root / (c.name if repeat == 1 else f"{c.name}-{r + 1}")
               for c in cases for r in range(repeat)}
    for folder in folders.values():
        if folder.exists():
            raise UserError(f"{folder} exists; give an empty --out folder so every case renders from scratch")
    if any(c.backend == "ray" for c in cases):
        from stereohead.render.ray_backend import import_ray

        import_ray()  # a clear error before any work
    for identity in range(*config.identities):  # into the disk cache, so no case pays for building heads
        cached_head(identity, config.head_detail)
    runs: dict[str, list[dict]] = {c.name: [] for c in cases}
    try:
        for r in range(repeat):
            for case in cases:
                run = config.replace(out=str(folders[case.name, r]), backend=case.backend, workers=case.workers,
                                     threads=case.threads, address=None, window=case.window)
                runs[case.name].append(_measure(case, run))
                if progress is not None:
                    progress(runs[case.name][-1])
    finally:
        if not keep and not scratch:
            shutil.rmtree(root, ignore_errors=True)
    return [_combine(runs[c.name]) for c in cases]


COLUMNS = (("name", "configuration", "{}"), ("pairs_per_s", "pairs/s", "{:.2f}"),
           ("pairs_per_s_rendering", "pairs/s excl. cluster start", "{:.2f}"),
           ("render_share", "share in mi.render", "{:.1%}"), ("pairs_per_cpu_s", "pairs/CPU-s", "{:.3f}"),
           ("peak_rss_mib", "peak RSS MiB", "{:.0f}"),
           ("bytes_per_pair", "bytes/pair", "{:,}"), ("projected_50k_h", "50k pairs h", "{:.2f}"),
           ("data_sha256", "data sha256", "{:.12}"))


def format_table(results: list[dict]) -> str:
    """A plain-text table of ``bench_render``'s results, one row per configuration."""
    head = [title for _, title, _ in COLUMNS]
    rows = [[fmt.format(r[key]) for key, _, fmt in COLUMNS] for r in results]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))) for row in rows]
    return "\n".join(lines)
