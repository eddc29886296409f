"""Speed of the whole estimator (disparity, detection, pattern, network, filter), one process.

For each rendered dataset (its rig: 320x240, 640x480, ...) the estimator runs
over its pairs after a few warm-up frames, with each backend asked for; prints
frames/s, ms a frame and the share of time per stage. Images are decoded before
the clock starts (a camera delivers them decoded).

    python benchmarks/estimator_speed.py DATA320 DATA640 [--model M] [--backends onnx,torch] [--frames 100]
"""

from __future__ import annotations

import argparse
import time

from stereohead import Estimator
from stereohead.data.renders import open_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("datasets", nargs="+", help="rendered datasets")
    ap.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    ap.add_argument("--backends", default="onnx,torch")
    ap.add_argument("--frames", type=int, default=100, help="timed frames per dataset")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1, help="network threads")
    args = ap.parse_args()
    print(f"{'dataset':<28}{'size':>9}{'backend':>8}{'frames/s':>10}{'ms':>8}   share of time")
    for path in args.datasets:
        ds = open_dataset(path)
        n = min(args.frames, len(ds))
        pairs = [(ds[i].left, ds[i].right) for i in range(n)]
        for backend in args.backends.split(","):
            est = Estimator.load(args.model, ds, backend=backend, threads=args.threads)
            for left, right in pairs[:args.warmup]:
                est.process(left, right)
            est.reset()
            stages: dict[str, float] = {}
            t0 = time.perf_counter()
            for left, right in pairs:
                r = est.process(left, right)
                for k, v in r.timings.items():
                    stages[k] = stages.get(k, 0.0) + v
            wall = time.perf_counter() - t0
            total = sum(stages.values())
            share = ", ".join(f"{k} {v / total:.0%}" for k, v in stages.items())
            print(f"{str(path)[-28:]:<28}{f'{ds.rig.width}x{ds.rig.height}':>9}{est.backend:>8}"
                  f"{n / wall:>10.1f}{1e3 * wall / n:>8.1f}   {share}")


if __name__ == "__main__":
    main()
