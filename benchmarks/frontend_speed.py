"""Speed of the estimator front end on one core: disparity + head detection + pattern.

Usage::

    python benchmarks/frontend_speed.py data/renders --n 300 [--detector disparity]

Runs :class:`stereohead.frontend.pipeline.FrontEnd` on the dataset's pairs in this process
with OpenCV limited to one thread, twice over the same pairs after a warm-up: once
the whole front end, once the disparity call alone (then each other stage alone). Prints frames per second, the
time per stage, and the share of the front end's time spent outside the disparity
call. With ``--cpu-time`` the times are the process's CPU time instead of wall time:
on a machine shared with other jobs that is close to what the front end would take
alone (one thread: CPU time is the time it ran), where wall time counts the waits.
"""

from __future__ import annotations

import argparse
import time

import cv2

from stereohead.data.renders import open_dataset
from stereohead.frontend.pattern import extract_pattern
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.refine import refine_disparity
from stereohead.frontend.stereo import compute_disparity, depth_from_disparity


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--n", type=int, default=300, help="pairs timed")
    ap.add_argument("--detector", default="disparity")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many passes")
    ap.add_argument("--cpu-time", action="store_true", help="time with the process's CPU time, not wall time")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    clock = time.process_time if args.cpu_time else time.perf_counter
    ds = open_dataset(args.dataset)
    pairs = [(s.left, s.right) for s in ds[: min(args.n, len(ds))]]
    front = FrontEnd(ds.rig, detector=args.detector)
    for left, right in pairs[:10]:
        front.process(left, right)

    def best(fn) -> float:
        times = []
        for _ in range(args.repeats):
            t0 = clock()
            fn()
            times.append((clock() - t0) / len(pairs))
        return min(times)

    def run_front():
        for left, right in pairs:
            front.process(left, right)

    def run_disparity():
        for left, right in pairs:
            compute_disparity(left, right, settings=front.stereo, orientation=ds.rig.orientation)

    results = [front.process(left, right) for left, right in pairs]
    found = [r for r in results if r.detection.found]

    def run_detect():
        for (left, _), r in zip(pairs, results):
            front.detector.detect(left, r.dmap)

    def run_extract():
        for (left, _), r in zip(pairs, found):
            extract_pattern(left, r.depth, r.detection.box, front.kind)

    def run_refine():
        for (left, right), r in zip(pairs, found):
            refine_disparity(left, right, r.dmap.disparity, r.detection.box, front.stereo, ds.rig.orientation)

    def run_depth():
        for r in results:
            depth_from_disparity(r.dmap.disparity, ds.rig)

    t_front, t_disp = best(run_front), best(run_disparity)
    t_detect, t_depth = best(run_detect), best(run_depth)
    t_extract = best(run_extract) * len(pairs) / max(len(found), 1) if found else float("nan")
    t_refine = best(run_refine) * len(pairs) / max(len(found), 1) if found else float("nan")
    print(f"{len(pairs)} pairs {ds.rig.width}x{ds.rig.height}, detector {args.detector}, one OpenCV thread; "
          f"head found in {len(found)}; {'CPU' if args.cpu_time else 'wall'} time")
    print(f"front end      {1e3 * t_front:7.2f} ms/frame  {1 / t_front:6.1f} frames/s")
    print(f"  disparity    {1e3 * t_disp:7.2f} ms  (compute_disparity incl. confidence)")
    print(f"  depth        {1e3 * t_depth:7.2f} ms")
    print(f"  detection    {1e3 * t_detect:7.2f} ms")
    print(f"  refinement   {1e3 * t_refine:7.2f} ms  (per detected head, refine_window {front.stereo.refine_window})")
    print(f"  pattern      {1e3 * t_extract:7.2f} ms  (per detected head)")
    print(f"share of the front end outside the disparity call: {100 * (t_front - t_disp) / t_front:.1f} %  "
          f"({100 * (t_front - t_disp) / t_disp:.1f} % on top of it)")


if __name__ == "__main__":
    main()
