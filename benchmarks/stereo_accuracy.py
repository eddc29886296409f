"""Disparity accuracy on head pixels against the renders' ground truth.

Usage::

    stereohead render --n 300 --lighting daylight --out data/bench/daylight   # one dataset per preset
    python benchmarks/stereo_accuracy.py data/bench/daylight data/bench/neon data/bench/side-lamp
    python benchmarks/stereo_accuracy.py --estimator data/newusers     # the estimator's matcher

Prints, per lighting preset and lux, the share of head pixels with a disparity
(``valid``), the share whose disparity (sub-pixel, 1/16 px) lies within 0.25 px and
1 px of the truth (pixels without a disparity count as misses), and the median
absolute error. By default the matcher is plain OpenCV StereoSGBM (how matchable
the renders are); ``--estimator`` uses :func:`stereohead.frontend.stereo.compute_disparity`
with its default settings (3-way SGBM, left-right check, speckle filter).
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import cv2
import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.frontend.stereo import compute_disparity


def sgbm(left_gray: np.ndarray, right_gray: np.ndarray, num_disparities: int = 32, block: int = 7) -> np.ndarray:
    """Plain OpenCV semi-global matching (full 8-path mode); float32 disparity in pixels, NaN where invalid.

    No tuning beyond the usual choices for a 320x240 pair: block 7, P1 = 4 b^2, P2 = 16 b^2,
    uniqueness 10, speckle filter 100 px / 2. On 60 default renders the 8-path mode (HH) scored
    0.77 and the 5-path 3-way mode 0.71 of head pixels within 0.25 px.
    """
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_disparities, blockSize=block,
        P1=4 * block * block, P2=16 * block * block, uniquenessRatio=10,
        speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_HH,
    )
    d = matcher.compute(left_gray, right_gray).astype(np.float32) / 16.0
    d[d < 0] = np.nan
    return d


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--limit", type=int, default=None, help="samples per dataset")
    ap.add_argument("--estimator", action="store_true", help="use the estimator's compute_disparity defaults")
    args = ap.parse_args(argv)
    stats = defaultdict(lambda: [0, 0, 0, [], 0])  # within 0.25, within 1, total, per-sample medians, valid
    for path in args.datasets:
        ds = open_dataset(path)
        if ds.rig.orientation != "horizontal":
            raise SystemExit(f"{path}: this benchmark expects a horizontal rig")
        count = len(ds) if args.limit is None else min(args.limit, len(ds))
        for i in range(count):
            s = ds[i]
            if args.estimator:
                d = compute_disparity(s.left, s.right).disparity
            else:
                d = sgbm(cv2.cvtColor(s.left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(s.right, cv2.COLOR_RGB2GRAY))
            m = s.mask & np.isfinite(s.disparity)
            if not m.any():
                continue
            err = np.abs(d[m] - s.disparity[m])
            err = np.where(np.isfinite(err), err, np.inf)
            key = (s.lighting, s.lux)
            st = stats[key]
            st[0] += int((err <= 0.25).sum())
            st[1] += int((err <= 1.0).sum())
            st[2] += int(m.sum())
            st[3].append(float(np.median(err)))
            st[4] += int(np.isfinite(d[m]).sum())
    print(f"{'lighting':<12}{'lux':>7}{'samples':>9}{'head px':>10}{'valid':>8}{'<=0.25px':>10}{'<=1px':>8}"
          f"{'median err':>12}")
    for (lighting, lux), (q, one, total, medians, valid) in sorted(stats.items()):
        print(f"{lighting:<12}{lux:>7.0f}{len(medians):>9}{total:>10}{valid / total:>8.3f}{q / total:>10.3f}"
              f"{one / total:>8.3f}"
              f"{np.median(medians):>11.3f}px")


if __name__ == "__main__":
    main()
