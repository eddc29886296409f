r"""Speed of one head detection (``detect()`` alone), on one core, by the detector's stages.

Usage::

    python benchmarks/detection_speed.py /work/data/det/portrait-640x480 /work/data/det/desk-320x240 ... \
        [--n N] [--repeat R] [--save REF.json] [--compare-to REF.json]

Each rendered set (full frames) is run as the estimator runs it: the front end of the set's
camera-to-head band (``FrontEnd(rig, distance=band)``, the band from the set's scenario as in
``benchmarks/detection.py --band``) gives the disparity (computed once a frame, before any clock
starts) and the detector. Then ``detect()`` is timed alone in thread CPU time
(:func:`time.thread_time`, OpenCV on one thread), ``--repeat`` passes over the frames, a frame's
time its fastest pass (what the code costs, less what the machine's other work adds). A last pass
with timers wrapped around the detector's stages (:data:`STAGES`) gives their shares of that pass's
time; what no stage holds (the scan's own loop, the choice of the head, its mask) is ``rest``.

Printed per set: frames, ms mean and median, the stages' shares, and the frames in which the face
cue ran (no disparity mass held a plausible head). ``--save`` writes every frame's found flag and
box; ``--compare-to`` reads such a file and counts the frames whose found flag or box differs,
the check that a change made the detector faster without changing what it finds.

Pin the process to one core (``taskset -c 1``): it runs on whichever core it is given.
"""

from __future__ import annotations

import argparse
import inspect
import json
import statistics
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.frontend.detect import disparity as disparity_module
from stereohead.frontend.detect.disparity import DisparityHeadDetector
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.stereo import DisparityMap
from stereohead.patterns.build import source_distance_band

#: The detector's stages: (label, where the function lives, its name). Methods are timed on the
#: detector instance, module functions in the disparity detector's module (where ``_scan`` looks
#: them up). Generators are timed step by step, so that what runs between their steps (the
#: candidates of a mass's near layers) is not counted twice. A name the detector lacks is skipped.
STAGES = (
    ("feature", "detector", "_feature_disparity16"),
    ("masses", "detector", "masses"),
    ("worth a look", "detector", "_worth_a_look"),
    ("region", "module", "matched_region"),
    ("candidates", "detector", "candidate"),
    ("near layers", "detector", "_near_layers"),
    ("face cue", "face", "faces"),
)


def load_set(path: str, n: int | None) -> tuple[str, FrontEnd, list[tuple[np.ndarray, DisparityMap]]]:
    """The set's name, its band's front end and its frames (left image, disparity), decoded and matched."""
    ds = open_dataset(path)
    ds.require_full_frames("the detection speed benchmark")
    front = FrontEnd(ds.rig, distance=source_distance_band(ds))
    count = len(ds) if n is None else min(n, len(ds))
    frames = []
    for i in range(count):
        s = ds[i]
        frames.append((s.left, front.disparity(s.left, s.right)))
    return Path(path).name, front, frames


def _timed(function, totals: dict[str, float], label: str):
    """``function`` with its thread CPU time added to ``totals[label]`` (a generator's, step by step)."""
    if inspect.isgeneratorfunction(function):
        def wrapper(*args, **kwargs):
            generator = function(*args, **kwargs)
            while True:
                t0 = time.thread_time()
                try:
                    item = next(generator)
                except StopIteration:
                    totals[label] += time.thread_time() - t0
                    return
                totals[label] += time.thread_time() - t0
                yield item
    else:
        def wrapper(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return function(*args, **kwargs)
            finally:
                totals[label] += time.thread_time() - t0
    return wrapper


def stage_times(detector: DisparityHeadDetector, frames: list) -> tuple[dict[str, float], float, int]:
    """Thread CPU seconds per stage over one pass of ``frames``, the pass's total, and the face cue's runs."""
    totals: dict[str, float] = defaultdict(float)
    owners = {"detector": detector, "module": disparity_module, "face": detector.face_cue}
    patched = []  # (owner, name, what to put back: None for an instance attribute, which is dropped)
    for label, owner_name, name in STAGES:
        owner = owners[owner_name]
        if owner is None or not hasattr(owner, name):
            continue
        original = getattr(owner, name)
        patched.append((owner, name, original if owner_name == "module" else None))
        setattr(owner, name, _timed(original, totals, label))
    face_runs = 0
    try:
        total = 0.0
        for left, dmap in frames:
            before = totals["face cue"]
            t0 = time.thread_time()
            detector.detect(left, dmap)
            total += time.thread_time() - t0
            face_runs += totals["face cue"] != before
    finally:
        for owner, name, original in patched:
            if original is None:
                delattr(owner, name)
            else:
                setattr(owner, name, original)
    return dict(totals), total, face_runs


def time_set(detector: DisparityHeadDetector, frames: list, repeat: int) -> tuple[list[float], list[dict]]:
    """Each frame's fastest ``detect()`` of ``repeat`` passes (thread CPU ms), and each frame's result."""
    best = [float("inf")] * len(frames)
    results: list[dict] = []
    for r in range(repeat):
        for i, (left, dmap) in enumerate(frames):
            t0 = time.thread_time()
            det = detector.detect(left, dmap)
            best[i] = min(best[i], 1e3 * (time.thread_time() - t0))
            if r == 0:
                results.append({"found": bool(det.found),
                                "box": None if det.box is None else [int(v) for v in det.box]})
    return best, results


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+", help="rendered sets of full frames")
    ap.add_argument("--n", type=int, default=None, help="frames per set (default: all)")
    ap.add_argument("--repeat", type=int, default=3, help="timed passes; a frame's time is its fastest")
    ap.add_argument("--save", default=None, metavar="REF.json", help="write every frame's found flag and box")
    ap.add_argument("--compare-to", default=None, metavar="REF.json",
                    help="count the frames whose found flag or box differs from this file's")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)  # one core, as on the robot
    reference = json.loads(Path(args.compare_to).read_text()) if args.compare_to else None
    saved: dict[str, list[dict]] = {}
    stage_names = [label for label, *_ in STAGES] + ["rest"]
    print(f"{'set':<20}{'size':>9}{'frames':>7}{'mean ms':>9}{'median':>8}{'face':>6}"
          + "".join(f"{s:>13}" for s in stage_names) + ("   differ" if reference is not None else ""))
    for path in args.datasets:
        name, front, frames = load_set(path, args.n)
        detector = front.detector
        ms, results = time_set(detector, frames, max(1, args.repeat))
        saved[name] = results
        totals, total, face_runs = stage_times(detector, frames)
        rest = total - sum(totals.values())
        shares = [totals.get(s, 0.0) / total if s != "rest" else rest / total for s in stage_names]
        differ = ""
        if reference is not None:
            ref = reference.get(name)
            differ = "   (not in reference)" if ref is None else f"   {sum(a != b for a, b in zip(ref, results))}"
            if ref is not None and len(ref) != len(results):
                differ += f" ({len(ref)} frames there)"
        rig = front.rig
        print(f"{name:<20}{f'{rig.width}x{rig.height}':>9}{len(frames):>7}{statistics.fmean(ms):>9.2f}"
              f"{statistics.median(ms):>8.2f}{face_runs:>6}" + "".join(f"{s:>13.1%}" for s in shares) + differ,
              flush=True)
    if args.save:
        Path(args.save).write_text(json.dumps(saved, indent=1))


if __name__ == "__main__":
    main()
