r"""Does the estimated pose keep its scale wherever the head is in the image? Fits over found heads.

Usage::

    python benchmarks/ray_bias.py D1 D2 ... [--model M] [--json FILE]

A crop shows the head as seen along the ray through it, while the label is the pose against the
camera's axes: a head 20 deg right of the optical axis that faces the camera has pan -20 deg and
a frontal-looking crop. For each rendered dataset (full frames, random poses) the full estimator
(no Kalman filter, the dataset's band) runs on every pair; over the heads it finds (IoU >= 0.5
with the true box), least squares give

* ``pan_est = a * pan + b * azimuth + c``, the azimuth being the angle of the true head box's
  centre right of the optical axis (``atan((u - cx) / fx)``), and
* ``tilt_est = a * tilt + b * elevation + c``, the elevation the angle above it
  (``atan((cy - v) / fy)``).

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

import numpy as np

from stereohead import Estimator, open_dataset
from stereohead.frontend.detect.base import box_iou
from stereohead.patterns.build import source_distance_band

PAN_BANDS = ((0.0, 30.0), (30.0, 60.0), (60.0, 90.0))


def fit(estimated: np.ndarray, true: np.ndarray, angle: np.ndarray) -> dict:
    """Least squares ``estimated = a * true + b * angle + c``, with the residual's RMS (deg)."""
    design = np.stack([true, angle, np.ones_like(true)], axis=1)
    (a, b, c), *_ = np.linalg.lstsq(design, estimated, rcond=None)
    residual = estimated - design @ np.array([a, b, c])
    return {"a": float(a), "b": float(b), "c": float(c), "rms": float(np.sqrt(np.mean(residual ** 2))),
            "n": int(len(true))}


def band_slopes(estimated: np.ndarray, true: np.ndarray) -> dict:
    """Slope of estimated on true pan within each |pan| band (NaN with fewer than 5 heads)."""
    out = {}
    for lo, hi in PAN_BANDS:
        pick = (np.abs(true) >= lo) & (np.abs(true) < hi)
        out[f"{lo:.0f}-{hi:.0f}"] = (float(np.polyfit(true[pick], estimated[pick], 1)[0]) if pick.sum() >= 5
                                     else math.nan)
    return out


def measure(path: str, model) -> dict:
    """The estimator over one dataset: per found head its true and estimated pan, tilt, azimuth, elevation."""
    ds = open_dataset(path)
    ds.require_full_frames("the ray-bias benchmark")
    rig = ds.rig
    est = Estimator.load(model, rig, filter=False, distance=source_distance_band(ds), report=lambda message: None)
    rows = []
    last = None
    for s in ds:
        if s.sequence != last:  # a new sequence (each random pose is one): its own camera, as validation runs it
            est.reset()
            last = s.sequence
        r = est.process(s.left, s.right)
        if not r.found or box_iou(r.box, s.head_box) < 0.5:
            continue
        x0, y0, x1, y1 = (float(v) for v in s.head_box)
        azimuth = math.degrees(math.atan(((x0 + x1) / 2 - rig.cx) / rig.fx))
        elevation = math.degrees(math.atan((rig.cy - (y0 + y1) / 2) / rig.fy))
        rows.append([s.pose[0], s.pose[1], r.raw[0], r.raw[1], azimuth, elevation])
    return {"dataset": path, "frames": len(ds), "rows": rows}


def summarise(rows: list) -> dict:
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 6)
    if len(a) < 5:
        return {"n": int(len(a))}
    pan, tilt, pan_est, tilt_est, azimuth, elevation = a.T
    return {"n": int(len(a)), "pan_mae": float(np.mean(np.abs(pan_est - pan))),
            "tilt_mae": float(np.mean(np.abs(tilt_est - tilt))),
            "pan_fit": fit(pan_est, pan, azimuth), "tilt_fit": fit(tilt_est, tilt, elevation),
            "azimuth_spread": float(np.std(azimuth)), "elevation_spread": float(np.std(elevation)),
            "pan_slopes": band_slopes(pan_est, pan)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("datasets", nargs="+", help="rendered dataset folders (full frames)")
    p.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--json", help="write every figure")
    args = p.parse_args(argv)
    results, every = [], []
    for path in args.datasets:
        m = measure(path, args.model)
        every += m["rows"]
        results.append({"dataset": path, **summarise(m["rows"])})
    results.append({"dataset": "all", **summarise(every)})
    for r in results:
        if "pan_fit" not in r:
            print(f"{r['dataset']}: {r['n']} heads found, too few to fit")
            continue
        pf, tf, sl = r["pan_fit"], r["tilt_fit"], r["pan_slopes"]
        print(f"{r['dataset']}: {r['n']} heads, pan / tilt MAE {r['pan_mae']:.2f} / {r['tilt_mae']:.2f}; "
              f"pan_est = {pf['a']:.2f} pan {pf['b']:+.2f} azimuth {pf['c']:+.1f} "
              f"(rms {pf['rms']:.1f}; azimuth spread {r['azimuth_spread']:.1f} deg); tilt_est = {tf['a']:.2f} tilt "
              f"{tf['b']:+.2f} elevation {tf['c']:+.1f} (rms {tf['rms']:.1f}; elevation spread "
              f"{r['elevation_spread']:.1f} deg); pan slope by |pan| "
              + ", ".join(f"{k}: {v:.2f}" for k, v in sl.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
