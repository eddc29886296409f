"""Speed of the whole estimator (disparity, detection, pattern, network, filter), on one core.

For each rendered dataset (its rig: 320x240, 640x480, ...) the estimator runs over
its pairs in order after a few warm-up frames, once with a full detection in every
frame (``full``) and once following the head between full detections (``track``,
the estimator's default for frames of one camera), with each backend asked for. It
starts a new track at each new sequence of the dataset. Prints frames/s (wall
clock), the CPU milliseconds a frame (what counts when other work shares the
machine), the share of time per stage, the share of frames found in a window about
the last head, the heads found (IoU >= 0.5 with the rendered box) and the pan / tilt
error on them (after the Kalman filter, the estimator's default). Images are
decoded before the clock starts (a camera delivers them decoded). The process is
pinned to one core and OpenCV and the network run on one thread.

    python benchmarks/estimator_speed.py DATA320 DATA640 [--model M] [--backends onnx,torch]
        [--frames 100] [--distance 0.4:4.5] [--modes full,track] [--track KEY=VALUE ...]

``--track`` sets fields of the ``track`` mode's :class:`~stereohead.frontend.track.TrackSettings`
(``--track face_cue=false redetect_every=20``).
"""

from __future__ import annotations

import argparse
import inspect
import os
import time

import cv2
import numpy as np

from stereohead import Estimator, TrackSettings
from stereohead.cli.experiments import settings
from stereohead.data.renders import open_dataset
from stereohead.frontend.detect.base import box_iou

MODES = {"full": False, "track": True}


def run(est: Estimator, frames: list, warmup: int) -> dict:
    """Time ``est`` over ``frames`` (left, right, sequence, head box, pan, tilt), a new track at each sequence."""
    for left, right, *_ in frames[:warmup]:
        est.process(left, right)
    stages: dict[str, float] = {}
    tracked = found = 0
    errors = []
    last = None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for left, right, sequence, head_box, pan, tilt in frames:
        if sequence != last:
            est.reset()
            last = sequence
        r = est.process(left, right)
        for k, v in r.timings.items():
            stages[k] = stages.get(k, 0.0) + v
        tracked += bool(r.frontend is not None and getattr(r.frontend, "tracked", False))
        if r.found and box_iou(r.box, head_box) >= 0.5:
            found += 1
            errors.append((abs(r.pan - pan), abs(r.tilt - tilt)))
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    mae = np.mean(errors, axis=0) if errors else (np.nan, np.nan)
    return {"wall": wall, "cpu": cpu, "stages": stages, "tracked": tracked, "found": found, "mae": mae}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("datasets", nargs="+", help="rendered datasets")
    ap.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    ap.add_argument("--backends", default="onnx,torch")
    ap.add_argument("--frames", type=int, default=100, help="timed frames per dataset")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--distance", default=None, metavar="LO:HI",
                    help="camera-to-head band, metres (default: the model's)")
    ap.add_argument("--modes", default="full,track", help=f"comma-separated, of {', '.join(MODES)}")
    ap.add_argument("--track", nargs="+", default=[], metavar="KEY=VALUE",
                    help="TrackSettings fields of the track mode")
    args = ap.parse_args()
    try:
        track = TrackSettings(**settings(args.track, "--track")) if args.track else True
    except (TypeError, ValueError) as e:
        ap.error(str(e))
    band = None if args.distance is None else tuple(float(v) for v in args.distance.split(":"))
    modes = args.modes.split(",")
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        ap.error(f"unknown modes {unknown}; choose from {', '.join(MODES)}")
    # An estimator from before tracking existed (a checkout on PYTHONPATH, for a before-and-after
    # row) runs full detections only.
    can_track = "track" in inspect.signature(Estimator).parameters
    if not can_track:
        modes = [m for m in modes if m == "full"]
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)
    print(f"{'dataset':<24}{'size':>9}{'backend':>8}{'mode':>6}{'frames/s':>10}{'ms':>7}{'cpu ms':>8}"
          f"{'tracked':>9}{'found':>8}{'pan/tilt':>12}   share of time")
    for path in args.datasets:
        ds = open_dataset(path)
        n = min(args.frames, len(ds))
        frames = [(s.left, s.right, s.sequence, np.asarray(s.head_box), s.pan, s.tilt)
                  for s in (ds[i] for i in range(n))]
        for backend in args.backends.split(","):
            for mode in modes:
                options = {"track": track if MODES[mode] else False} if can_track else {}
                est = Estimator.load(args.model, ds, backend=backend, threads=1, distance=band, **options)
                r = run(est, frames, args.warmup)
                total = sum(r["stages"].values())
                share = ", ".join(f"{k} {v / total:.0%}" for k, v in r["stages"].items())
                found, mae = f"{r['found']}/{n}", r["mae"]
                print(f"{str(path)[-24:]:<24}{f'{ds.rig.width}x{ds.rig.height}':>9}{est.backend:>8}{mode:>6}"
                      f"{n / r['wall']:>10.1f}{1e3 * r['wall'] / n:>7.1f}{1e3 * r['cpu'] / n:>8.1f}"
                      f"{r['tracked'] / n:>9.0%}{found:>8}{f'{mae[0]:.2f}/{mae[1]:.2f}':>12}   {share}", flush=True)


if __name__ == "__main__":
    main()
