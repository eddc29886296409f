r"""The head net against the disparity detector on render sets: found / false / missed per set and scenario.

Usage::

    python benchmarks/head_net.py SET[@LO:HI] ... [--net DIR] [--json FILE]

Each set (a rendered dataset of full frames; ``@LO:HI`` keeps the frames of identities LO to HI-1,
e.g. the people a training held out) runs through its band's front end as the estimator runs it
(``FrontEnd(rig, distance=band)``, the band of the set's scenario), and each frame's disparity goes
to three detectors: the front end's own (``disparity``), the head net (``net``) and the head net
with the disparity detector where the net finds no head (``net+disparity``, ``fallback=True``).
Scored against the rendered ``head_box``: found (IoU >= 0.5), false (a box elsewhere), missed;
with the mean thread CPU time of one ``detect()``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2

from stereohead.data.renders import open_dataset
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.detect.net import DEFAULT_HEAD_NET, NetHeadDetector
from stereohead.frontend.pipeline import FrontEnd
from stereohead.patterns.build import source_distance_band

OUTCOMES = ("found", "false", "missed")


def score_set(spec: str, net: Path) -> dict:
    """Counts and times of the three detectors on one set (``PATH`` or ``PATH@LO:HI``)."""
    path, _, ids = spec.partition("@")
    lo, hi = (int(v) for v in ids.split(":")) if ids else (0, 1 << 62)
    ds = open_dataset(path)
    band = source_distance_band(ds)
    front = FrontEnd(ds.rig, distance=band)
    options = NetHeadDetector.band_options(band) if band is not None else {}
    detectors = {"disparity": front.detector,
                 "net": NetHeadDetector(ds.rig, net_folder=net, **options),
                 "net+disparity": NetHeadDetector(ds.rig, net_folder=net, fallback=True, **options)}
    counts = {(name, "all"): dict.fromkeys(OUTCOMES, 0) for name in detectors}
    seconds = dict.fromkeys(detectors, 0.0)
    frames = 0
    for sample in ds:
        if not lo <= sample.identity < hi:
            continue
        frames += 1
        dmap = front.disparity(sample.left, sample.right)
        for name, detector in detectors.items():
            start = time.thread_time()
            found = detector.detect(sample.left, dmap)
            seconds[name] += time.thread_time() - start
            outcome = "missed" if not found.found else ("found" if box_iou(found.box, sample.head_box) >= 0.5
                                                        else "false")
            for scenario in ("all", str(sample.scenario)):
                counts.setdefault((name, scenario), dict.fromkeys(OUTCOMES, 0))[outcome] += 1
    return {"set": spec, "frames": frames, "band": band,
            "ms": {name: 1e3 * s / max(frames, 1) for name, s in seconds.items()},
            "counts": [{"detector": n, "scenario": s, **c} for (n, s), c in counts.items()]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sets", nargs="+", metavar="SET[@LO:HI]")
    ap.add_argument("--net", type=Path, default=DEFAULT_HEAD_NET, help="head net folder (default: the shipped one)")
    ap.add_argument("--json", type=Path, help="write the counts")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)  # one core, as on the robot
    import torch

    torch.set_num_threads(1)
    results, total = [], {}
    for spec in args.sets:
        r = score_set(spec, args.net)
        results.append(r)
        print(f"{r['set']} ({r['frames']} frames, band {r['band']}); ms a frame: "
              + ", ".join(f"{k} {v:.1f}" for k, v in r["ms"].items()))
        for c in r["counts"]:
            print(f"  {c['detector']:<14} {c['scenario']:<9} " + " / ".join(str(c[o]) for o in OUTCOMES))
            if c["scenario"] == "all":
                t = total.setdefault(c["detector"], dict.fromkeys(OUTCOMES, 0))
                for o in OUTCOMES:
                    t[o] += c[o]
    print("all sets, found / false / missed: " + "; ".join(f"{k} " + " / ".join(str(v[o]) for o in OUTCOMES)
                                                          for k, v in total.items()))
    if args.json:
        args.json.write_text(json.dumps({"results": results, "total": total}, indent=1, default=float))


if __name__ == "__main__":
    main()
