r"""How well do the head detectors find the rendered heads? Detection, false-detection and miss rates.

Usage::

    python benchmarks/detection.py data/newuser data/robot data/studio \
        [--methods disparity,skin] [--n N] [--min-depth M | --max-disparity N | --band] [--match-border on|off]

For every sample the pair goes through :func:`stereohead.frontend.stereo.compute_disparity`
(default :class:`StereoSettings`; ``--min-depth`` sets the search range from each
dataset's rig, :func:`stereohead.frontend.stereo.search_range`; ``--band`` sets it, and the disparity
detector's far end, from each dataset's camera-to-head band as the front end does) and each detector; a
detector is reset whenever
the sample's sequence changes (in a random dataset every sample is its own
sequence, so the skin detector initialises from Viola-Jones on every frame).
The result is scored against the ground-truth ``head_box`` (used here only):

* detected: found and IoU >= 0.5;
* false detection: found and IoU < 0.5;
* miss: not found.

Printed per dataset x method x lighting x scenario x lux, per dataset x method x
lighting x scenario, and over all datasets per method x lighting x scenario and
per method x scenario: counts and rates, mean IoU of the found heads, and the mean and 95th
percentile wall time of one ``detect()`` call plus its mean thread CPU time
(single-threaded OpenCV; on a busy machine the CPU time is the fairer cost).
Then, per method x scenario, the same for the heads whose true box reaches into the
band of ``num_disparities`` columns at the left border (the band OpenCV cannot match
without ``match_border``) and for the others. Last, per dataset, the frames with a
hand at the face against the others, and what a false box covers most in the class
image (the body, arms and hands included; the head; the background).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from stereohead.data.renders import CLASS_BACKGROUND, CLASS_BODY, CLASS_HEAD, CLASS_UNLABELLED, open_dataset
from stereohead.frontend.detect import DETECTORS, make_detector
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.stereo import StereoSettings, compute_disparity, nearest_depth, search_range
from stereohead.patterns.build import source_distance_band

IOU_HIT = 0.5


def score_dataset(path: str, methods: list[str], n: int | None, stereo: dict | None = None,
                  min_depth: float | None = None, band: bool = False) -> list[dict]:
    """One record per (sample, method): grouping keys, found, IoU, wall and thread-CPU ms of detect().

    ``stereo`` holds :class:`StereoSettings` fields; ``min_depth`` (metres), if
    given, sets ``max_disparity`` from the dataset's rig; ``band`` sets the search range
    and the detectors' working space from the dataset's distance band, as the estimator
    of a model trained on such renders does (:class:`~stereohead.frontend.pipeline.FrontEnd`).
    """
    ds = open_dataset(path)
    ds.require_full_frames("the detection benchmark")
    fields = dict(stereo or {})
    distance = source_distance_band(ds) if band else None
    if distance is not None:
        fields.setdefault("max_disparity", StereoSettings.for_rig(ds.rig, nearest_depth(distance)).max_disparity)

    def options(method: str) -> dict:  # the band's options of a method tuned to the working distance
        band_options = getattr(DETECTORS[method], "band_options", None)
        return band_options(distance) if distance is not None and band_options is not None else {}

    detectors = {m: make_detector(m, ds.rig, **options(m)) for m in methods}
    if min_depth is not None:
        fields["max_disparity"] = search_range(ds.rig, min_depth)
    settings = StereoSettings(**fields)
    # Heads whose box reaches into the band a search range leaves at the left (top, for a vertical rig).
    band_axis = 0 if ds.rig.orientation == "horizontal" else 1
    records = []
    count = len(ds) if n is None else min(n, len(ds))
    last_sequence = None
    for i in range(count):
        s = ds[i]
        if s.sequence != last_sequence:
            for detector in detectors.values():
                detector.reset()
            last_sequence = s.sequence
        dmap = compute_disparity(s.left, s.right, settings=settings, orientation=ds.rig.orientation)
        for method, detector in detectors.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            det = detector.detect(s.left, dmap)
            ms, cpu_ms = 1000.0 * (time.perf_counter() - t0), 1000.0 * (time.thread_time() - c0)
            iou = box_iou(det.box, s.head_box) if det.found else 0.0
            posture = s.meta.get("posture") or {}
            records.append({"method": method, "lighting": s.lighting, "scenario": s.scenario,
                            "lands on": landing(det.box, s.classes) if det.found and iou < IOU_HIT else "-",
                            "hand at face": "hand" if posture.get("gesture") else "no hand",
                            "lux": float(s.lux), "found": bool(det.found), "iou": iou, "ms": ms, "cpu_ms": cpu_ms,
                            "dataset": Path(path).name,
                            "left band": "in band" if s.head_box[band_axis] < settings.num_disparities else "outside"})
    return records


#: Names of the class image's values.
CLASS_NAMES = {CLASS_BACKGROUND: "background", CLASS_HEAD: "head", CLASS_BODY: "body", CLASS_UNLABELLED: "unlabelled"}


def landing(box, classes: np.ndarray) -> str:
    """What most of a (missed) box covers in the class image: head, body (arms and hands too) or background."""
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    patch = classes[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)]
    if patch.size == 0:
        return "background"
    values, counts = np.unique(patch, return_counts=True)
    return CLASS_NAMES.get(int(values[np.argmax(counts)]), "unlabelled")


def _row(label: str, group: list[dict]) -> str:
    n = len(group)
    hit = sum(r["found"] and r["iou"] >= IOU_HIT for r in group)
    false = sum(r["found"] and r["iou"] < IOU_HIT for r in group)
    miss = n - hit - false
    found_iou = [r["iou"] for r in group if r["found"]]
    mean_iou = np.mean(found_iou) if found_iou else float("nan")
    ms = np.array([r["ms"] for r in group])
    cpu = np.array([r["cpu_ms"] for r in group])
    return (f"{label}{n:>6}{hit:>6}{false:>6}{miss:>6}{hit / n:>8.1%}{false / n:>8.1%}{miss / n:>8.1%}"
            f"{mean_iou:>7.3f}{ms.mean():>8.2f}{np.percentile(ms, 95):>8.2f}{cpu.mean():>8.2f}")


def print_tables(records: list[dict]) -> None:
    """The per-dataset tables (per lux, per lighting x scenario) and the summaries over all datasets."""
    head = (f"{'n':>6}{'det':>6}{'false':>6}{'miss':>6}{'det %':>8}{'false %':>8}{'miss %':>8}"
            f"{'IoU':>7}{'ms':>8}{'ms p95':>8}{'cpu ms':>8}")
    for keys, title in ((("dataset", "method", "lighting", "scenario", "lux"), "per dataset x lux"),
                        (("dataset", "method", "lighting", "scenario"), "per dataset x lighting x scenario"),
                        (("method", "lighting", "scenario"), "per lighting x scenario, all datasets"),
                        (("method", "scenario"), "per scenario, all datasets"),
                        (("method", "scenario", "left band"), "per scenario and left band, all datasets"),
                        (("dataset", "method", "hand at face"), "per dataset, with and without a hand at the face"),
                        (("dataset", "method", "lands on"), "per dataset, by what a false box covers most "
                                                            "(class image; '-' = detected or missed)")):
        groups = defaultdict(list)
        for r in records:
            groups[tuple(r[k] for k in keys)].append(r)
        widths = {"dataset": 19, "method": 11, "lighting": 11, "scenario": 10, "lux": 6, "left band": 10,
                  "hand at face": 13, "lands on": 12}
        print(f"\n== {title} (detected: IoU >= {IOU_HIT}; IoU: mean over found heads; ms: wall time of one "
              "detect() call, mean and 95th percentile; cpu ms: its thread CPU time)")
        print("".join(f"{k:<{widths[k]}}" for k in keys) + head)
        for key in sorted(groups):
            label = "".join(f"{(f'{v:.0f}' if isinstance(v, float) else v):<{widths[k]}}" for k, v in zip(keys, key))
            print(_row(label, groups[key]))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--methods", default=",".join(DETECTORS), help="comma-separated detector names")
    ap.add_argument("--n", type=int, default=None, help="samples per dataset (default: all)")
    ap.add_argument("--min-depth", type=float, default=None,
                    help="nearest depth to search, metres: the search range from each dataset's rig")
    ap.add_argument("--max-disparity", type=int, default=None, help="search range in pixels (default 64)")
    ap.add_argument("--match-border", choices=("on", "off"), default=None,
                    help="match the left band the search range leaves (default: StereoSettings')")
    ap.add_argument("--band", action="store_true",
                    help="search range and working space from each dataset's distance band, as the front end "
                         "of a model trained on such renders sets them")
    args = ap.parse_args(argv)
    if sum(x is not None for x in (args.min_depth, args.max_disparity)) + args.band > 1:
        raise SystemExit("give one of --min-depth, --max-disparity and --band")
    stereo = {}
    if args.max_disparity is not None:
        stereo["max_disparity"] = args.max_disparity
    if args.match_border is not None:
        stereo["match_border"] = args.match_border == "on"
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in DETECTORS]
    if unknown:
        raise SystemExit(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(DETECTORS)}")
    cv2.setNumThreads(1)  # timings of one core, as on the robot
    records = []
    for path in args.datasets:
        records += score_dataset(path, methods, args.n, stereo, args.min_depth, args.band)
    print_tables(records)


if __name__ == "__main__":
    main()
