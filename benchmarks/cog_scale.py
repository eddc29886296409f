"""Fit the scale ``s`` of the second paper's centre-of-gravity yaw (eq. 3) on renders of training people.

For every pair the estimator's own front end finds the head; the normalised
offset ``(C_gravity - C_head) / (E_head - C_head)`` is computed with ``s = 1``
and ``s`` is the least-squares slope of the true pan on it (through the
origin), over frames whose detection overlaps the true head (IoU >= 0.5).
Prints ``s``, the resulting pan MAE and the correlation, per window height and
confidence threshold of the feature.
Use training identities only (the value becomes :data:`stereohead.frontend.cog.COG_SCALE_DEG`).

    python benchmarks/cog_scale.py T --n 600
"""

from __future__ import annotations

import argparse

import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.frontend.cog import COG_LIMIT_DEG, COG_WINDOW, cog_yaw
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.stereo import morphological_feature


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", help="rendered dataset of training identities")
    ap.add_argument("--n", type=int, default=600, help="pairs used (the first N)")
    ap.add_argument("--windows", default="0.6,0.8,1.0", help="window heights (share of the head box) to compare")
    ap.add_argument("--thresholds", default="0.8,0.85,0.9", help="confidence thresholds of the feature to compare")
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    front = FrontEnd(ds.rig, kind="gray")
    cases = [(float(h), float(t)) for h in args.windows.split(",") for t in args.thresholds.split(",")]
    offsets = {c: [] for c in cases}
    pans = []
    last = None
    for i in range(min(args.n, len(ds))):
        s = ds[i]
        if s.sequence != last:  # a new sequence (each random pose is one): its own camera
            front.reset()
            last = s.sequence
        r = front.process(s.left, s.right)
        det = r.detection
        if not det.found or box_iou(det.box, s.head_box) < 0.5:
            continue
        features = {t: morphological_feature(r.dmap, t) for t in {c[1] for c in cases}}
        values = {(h, t): cog_yaw(features[t], det.box, head_mask=det.mask, scale_deg=1.0, window=(COG_WINDOW[0], h))
                  for h, t in cases}
        if not all(np.isfinite(v) for v in values.values()):
            continue
        pans.append(float(s.pose[0]))
        for c in cases:
            offsets[c].append(values[c])
    pan = np.array(pans)
    print(f"{len(pan)} frames with the head found (of the first {min(args.n, len(ds))})")
    print(f"{'window h':>9} {'conf >':>7} {'s (deg)':>9} {'pan MAE':>9} {'corr':>6}   (predicting 0 everywhere: MAE "
          f"{np.mean(np.abs(pan)):.1f})")
    for h, t in cases:
        x = np.array(offsets[(h, t)])
        s = float(np.dot(x, pan) / np.dot(x, x))
        mae = float(np.mean(np.abs(np.clip(s * x, -COG_LIMIT_DEG, COG_LIMIT_DEG) - pan)))
        print(f"{h:>9.2f} {t:>7.2f} {s:>9.1f} {mae:>9.2f} {np.corrcoef(x, pan)[0, 1]:>6.3f}")


if __name__ == "__main__":
    main()
