"""Render throughput, overhead over mi.render, and memory over a long run.

Usage::

    python benchmarks/throughput.py --n 2000 --spp 16 --resolution 320x240

Renders ``n`` samples of the default recipe in this process (one worker, all
cores, nothing written to disk), after building every identity's head and
rendering ``warmup`` samples that load the scenes and compile the kernels. Reports pairs per second, the ratio of
the whole per-sample loop's time to the time spent inside ``mi.render`` alone, resident
memory at the end of warm-up and at the end, and the projected time for
``stereohead render --n 50000``.
"""

from __future__ import annotations

import argparse
import resource
import time

from stereohead.render.config import load_config
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.worker import Worker


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--resolution", default="320x240")
    ap.add_argument("--report-every", type=int, default=250)
    args = ap.parse_args(argv)
    config = load_config(spp=args.spp, resolution=args.resolution)
    mi = load_mitsuba(config.variant, config.spectral)
    worker = Worker(config, mi)
    t = time.perf_counter()
    worker.prepare()  # steady state: every identity's head built and cached, as after the first minutes of a long run
    print(f"built {config.identities[1] - config.identities[0]} heads in {time.perf_counter() - t:.1f} s")
    for i in range(args.warmup):
        worker.render_sample(sample_spec(config, 10**6 + i))
    rss0 = rss_mib()
    worker.timing.render = worker.timing.total = 0.0
    t0 = time.perf_counter()
    for i in range(args.n):
        worker.render_sample(sample_spec(config, i))
        if args.report_every and (i + 1) % args.report_every == 0:
            print(f"  {i + 1:6d} samples  rss {rss_mib():8.1f} MiB  "
                  f"{(i + 1) / (time.perf_counter() - t0):.2f} pairs/s", flush=True)
    wall = time.perf_counter() - t0
    rss1 = rss_mib()
    rate = args.n / wall
    print(f"variant {mi.variant()}, {config.resolution[0]}x{config.resolution[1]}, {config.spp} spp, "
          f"lighting {','.join(config.lighting)}")
    print(f"pairs/s: {rate:.2f}  ({wall / args.n * 1000:.0f} ms per pair)")
    print(f"loop / mi.render time: {worker.timing.total / worker.timing.render:.3f}  "
          f"(mi.render {worker.timing.render / args.n * 1000:.0f} ms, "
          f"whole loop {worker.timing.total / args.n * 1000:.0f} ms per pair)")
    print(f"wall / mi.render time: {wall / worker.timing.render:.3f}")
    print(f"RSS after warm-up {rss0:.1f} MiB, after {args.n} pairs {rss1:.1f} MiB: "
          f"growth {100 * (rss1 / rss0 - 1):+.1f} %")
    print(f"projected time for --n 50000 (one process): {50000 / rate / 3600:.2f} h")


if __name__ == "__main__":
    main()
