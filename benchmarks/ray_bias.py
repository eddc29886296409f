r"""Does the estimated pose keep its scale wherever the head is in the image? Fits over found heads.

Usage::

    python benchmarks/ray_bias.py D1 D2 ... [--model M] [--json FILE]

A crop shows the head as seen along the ray through it, while the label is the pose against the
camera's axes: a head 20 deg right of the optical axis that faces the camera has pan -20 deg and
a frontal-looking crop. For each rendered dataset (full frames, random poses) the full estimator
(no Kalman filter, the dataset's band) runs on every pair; over the heads it finds (IoU >= 0.5
with the true box), least squares give

* ``pan_est = a * pan + b * azimuth + c`` and
* ``tilt_est = a * tilt + b * elevation + c``,

the azimuth and elevation those of the found box's centre
(:func:`stereohead.frontend.aim.box_ray_angles`), the fit that of
:mod:`stereohead.eval.ray_share` (``stereohead ray-share`` records its ``b`` with a model). The
estimator runs as it is, so a model that records a ray share has it taken off.

A pose that keeps its scale has ``a = 1`` and ``b = 0``; a net that reports the pose against
the ray has ``b = 1`` for pan (a head facing the camera from the side shows a frontal crop).
Printed per dataset and over all: pan and tilt MAE over the heads found, the two fits, the
azimuth and elevation spread, and the slope of estimated on true pan within |pan| bands
(0-30, 30-60, 60-90 deg).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import fields

import numpy as np

from stereohead import Estimator, open_dataset
from stereohead.eval.frames import IOU_FOUND, FrameRecords, run_estimator_on
from stereohead.eval.ray_share import fit_ray_share
from stereohead.model.loading import load_model
from stereohead.patterns.build import source_distance_band
from stereohead.runtime.estimator import resolve_model_dir

PAN_BANDS = ((0.0, 30.0), (30.0, 60.0), (60.0, 90.0))


def band_slopes(estimated: np.ndarray, true: np.ndarray) -> dict:
    """Slope of estimated on true pan within each |pan| band (NaN with fewer than 5 heads)."""
    out = {}
    for lo, hi in PAN_BANDS:
        pick = (np.abs(true) >= lo) & (np.abs(true) < hi)
        out[f"{lo:.0f}-{hi:.0f}"] = (float(np.polyfit(true[pick], estimated[pick], 1)[0]) if pick.sum() >= 5
                                     else math.nan)
    return out


def measure(path: str, model):
    """The estimator (no filter, the dataset's band) over one dataset: its frame records."""
    ds = open_dataset(path)
    band = source_distance_band(ds)
    return run_estimator_on(lambda rig: Estimator(rig, model, filter=False, distance=band,
                                                  report=lambda message: None), [ds], progress=False)


def summarise(records) -> dict:
    pick = records.found & (records.iou >= IOU_FOUND)
    n = int(pick.sum())
    if n < 5:
        return {"n": n}
    true, raw = records.truth[pick], records.raw[pick]
    fit = fit_ray_share(records)
    return {"n": n, "pan_mae": float(np.mean(np.abs(raw[:, 0] - true[:, 0]))),
            "tilt_mae": float(np.mean(np.abs(raw[:, 1] - true[:, 1]))),
            "pan_fit": fit.pan.to_dict(), "tilt_fit": fit.tilt.to_dict(),
            "azimuth_spread": fit.pan.spread, "elevation_spread": fit.tilt.spread,
            "pan_slopes": band_slopes(raw[:, 0], true[:, 0])}


def concatenate(parts: list) -> FrameRecords:
    """The frame records of several datasets as one (arrays joined, dicts of arrays joined per key)."""
    def join(values):
        if isinstance(values[0], np.ndarray):
            return np.concatenate(values)
        if isinstance(values[0], dict):
            return {k: join([v[k] for v in values]) for k in values[0]}
        return [x for v in values for x in v]

    return FrameRecords(**{f.name: join([getattr(p, f.name) for p in parts]) for f in fields(FrameRecords)})


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("datasets", nargs="+", help="rendered dataset folders (full frames)")
    p.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--json", help="write every figure")
    args = p.parse_args(argv)
    model = load_model(resolve_model_dir(args.model))
    results, every = [], []
    for path in args.datasets:
        records = measure(path, model)
        every.append(records)
        results.append({"dataset": path, **summarise(records)})
    results.append({"dataset": "all", **summarise(concatenate(every))})
    for r in results:
        if "pan_fit" not in r:
            print(f"{r['dataset']}: {r['n']} heads found, too few to fit")
            continue
        pf, tf, sl = r["pan_fit"], r["tilt_fit"], r["pan_slopes"]
        print(f"{r['dataset']}: {r['n']} heads, pan / tilt MAE {r['pan_mae']:.2f} / {r['tilt_mae']:.2f}; "
              f"pan_est = {pf['a']:.2f} pan {pf['b']:+.2f} (+-{pf['b_error']:.2f}) azimuth {pf['c']:+.1f} "
              f"(rms {pf['rms']:.1f}; azimuth spread {r['azimuth_spread']:.1f} deg); tilt_est = {tf['a']:.2f} tilt "
              f"{tf['b']:+.2f} (+-{tf['b_error']:.2f}) elevation {tf['c']:+.1f} (rms {tf['rms']:.1f}; elevation "
              f"spread {r['elevation_spread']:.1f} deg); pan slope by |pan| "
              + ", ".join(f"{k}: {v:.2f}" for k, v in sl.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
