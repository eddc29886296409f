"""Depth levers that were measured and not kept: the figures of docs/benchmarks.md, "Depth quality".

Usage::

    python benchmarks/depth_levers.py V640 --lever refine-lk --window 9
    python benchmarks/depth_levers.py V640 --lever presmooth --sigma 1.0
    python benchmarks/depth_levers.py V640 --lever wls --wls-lambda 2000 --wls-sigma 0.8   # needs cv2.ximgproc
    python benchmarks/depth_levers.py V640 --lever diagnose                                 # where the error lies
    python benchmarks/depth_levers.py V640 --lever oracle --window 11                       # the images' floor

Each lever changes the disparity of the front end's default matcher
(``StereoSettings.for_rig``, before the sub-pixel refinement the front end then
runs, which is measured with ``depth_quality.py --set refine_window=N``) and is scored as in
``benchmarks/depth_quality.py`` (depth-pattern error and head depth noise against exact depth, ground-truth box,
default anchor), plus the median absolute disparity error on head pixels and the
time the lever adds per pair:

``refine-lk``
    Sub-pixel refinement: one Lucas-Kanade step per pixel from SGBM's rounded
    disparity, the window shifted by that integer (no interpolation), inside the
    pattern box.
``presmooth``
    Both images Gaussian-blurred before matching (less sensor noise, less texture).
``wls``
    OpenCV-contrib's edge-aware weighted-least-squares disparity filter
    (``cv2.ximgproc.createDisparityWLSFilterGeneric``, guided by the left image; the
    package ``opencv-contrib-python-headless`` of the same version as OpenCV).
``oracle``
    The floor the images set: the front end's sub-pixel refinement
    (:func:`stereohead.frontend.refine.refine_disparity`, window ``--window``) started from the
    renderer's exact disparity instead of SGBM's. What is left is the error a window
    matcher makes on these images even when it starts at the answer: render and sensor
    noise, and the window's own averaging.
``diagnose``
    No change; prints SGBM's signed disparity error by the truth's fractional
    disparity (pixel locking) and by local texture strength.

These are measurement tools for the record, not estimator code.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import cv2
import numpy as np
from depth_quality import depth_noise, pattern_error

from stereohead.data.renders import open_dataset
from stereohead.frontend.pattern import extract_pattern, pattern_box
from stereohead.frontend.refine import refine_disparity
from stereohead.frontend.stereo import StereoSettings, _matcher, compute_disparity, depth_from_disparity

LEVERS = ("none", "refine-lk", "presmooth", "wls", "oracle", "diagnose")


def _gray(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def refine_lk(left: np.ndarray, right: np.ndarray, d: np.ndarray, box: np.ndarray, window: int) -> np.ndarray:
    """One Lucas-Kanade step from round(d), inside the (grown) pattern box; steps over 1 px are refused."""
    h, w = d.shape
    x0, y0, x1, y1 = pattern_box(box)
    x0, y0 = max(int(x0) - window, 0), max(int(y0) - window, 0)
    x1, y1 = min(int(np.ceil(x1)) + window, w), min(int(np.ceil(y1)) + window, h)
    lg = left[y0:y1, x0:x1].astype(np.float32)
    rg = right.astype(np.float32)
    grad = cv2.Sobel(rg, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
    dr = d[y0:y1, x0:x1]
    valid = np.isfinite(dr)
    k_map = np.where(valid, np.round(dr), -1).astype(int)
    refined = np.full(dr.shape, np.nan, np.float32)
    size = (window, window)
    for k in np.unique(k_map[valid]):
        if x0 - k < 0:
            continue
        # R(x - k) = L(x + delta) ~ L + delta * G with delta = d - k: delta = -sum(e G) / sum(G^2).
        shifted, g = rg[y0:y1, x0 - k:x1 - k], grad[y0:y1, x0 - k:x1 - k]
        e = lg - shifted
        e = e - cv2.boxFilter(e, -1, size)
        g = g - cv2.boxFilter(g, -1, size)
        num = cv2.boxFilter(e * g, -1, size, normalize=False)
        den = cv2.boxFilter(g * g, -1, size, normalize=False)
        refined[k_map == k] = (k - num / np.maximum(den, 1e-3))[k_map == k]
    ok = valid & np.isfinite(refined) & (np.abs(refined - dr) <= 1.0)
    out = d.copy()
    out[y0:y1, x0:x1][ok] = refined[ok]
    return out


def wls(left: np.ndarray, right: np.ndarray, settings: StereoSettings, lam: float, sigma: float) -> np.ndarray:
    """SGBM disparity through ximgproc's WLS filter (left image as guide); invalid stays invalid."""
    if not hasattr(cv2, "ximgproc"):
        raise SystemExit("--lever wls needs cv2.ximgproc: pip install opencv-contrib-python-headless=="
                         f"{cv2.__version__}.* into this environment (it replaces cv2)")
    raw = _matcher(settings, left.shape).compute(left, right)
    f = cv2.ximgproc.createDisparityWLSFilterGeneric(False)
    f.setLambda(lam)
    f.setSigmaColor(sigma)
    d = f.filter(raw, left).astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    d[:, :settings.num_disparities] = np.nan
    return d


def diagnose(paths: list[str]) -> None:
    """SGBM's signed disparity error on head pixels by fractional truth and by texture strength."""
    err, frac, tex = [], [], []
    for path in paths:
        ds = open_dataset(path)
        settings = StereoSettings.for_rig(ds.rig)
        for s in ds:
            d = compute_disparity(s.left, s.right, settings=settings).disparity
            g = _gray(s.left).astype(np.float32)
            gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
            m = s.mask & np.isfinite(d) & np.isfinite(s.disparity)
            err.append((d - s.disparity)[m])
            frac.append(s.disparity[m] % 1)
            tex.append(np.sqrt(cv2.boxFilter(gx * gx, -1, (9, 9)))[m])
    e, f, t = np.concatenate(err), np.concatenate(frac), np.concatenate(tex)
    print(f"{e.size} head pixels; median signed error {np.median(e):+.3f} px, "
          f"median |error| {np.median(np.abs(e)):.3f}")
    for b in range(10):
        sel = (f >= b / 10) & (f < (b + 1) / 10)
        print(f"  fractional truth {b / 10:.1f}-{(b + 1) / 10:.1f}: median {np.median(e[sel]):+.3f} px, "
              f"|error| {np.median(np.abs(e[sel])):.3f}")
    edges = np.percentile(t, [0, 20, 40, 60, 80, 100])
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (t >= lo) & (t <= hi)
        print(f"  x-gradient rms {lo:5.1f}-{hi:5.1f} gray/px: median |error| {np.median(np.abs(e[sel])):.3f} px")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--lever", choices=LEVERS, default="none")
    ap.add_argument("--window", type=int, default=9, help="refinement window (odd, px)")
    ap.add_argument("--sigma", type=float, default=1.0, help="presmooth: Gaussian sigma in px")
    ap.add_argument("--wls-lambda", type=float, default=8000.0)
    ap.add_argument("--wls-sigma", type=float, default=1.5)
    args = ap.parse_args(argv)
    if args.lever == "diagnose":
        diagnose(args.datasets)
        return
    rows, disparity_errors, added, pairs = [], [], 0.0, 0
    for path in args.datasets:
        ds = open_dataset(path)
        if ds.rig.orientation != "horizontal":
            raise SystemExit(f"{path}: this benchmark expects a horizontal rig")
        settings = StereoSettings.for_rig(ds.rig)
        for s in ds:
            if s.head_box[0] < 0:
                continue
            left, right = _gray(s.left), _gray(s.right)
            t0 = time.perf_counter()
            if args.lever == "presmooth":
                left, right = (cv2.GaussianBlur(x, (0, 0), args.sigma) for x in (left, right))
            if args.lever == "wls":
                d = wls(left, right, settings, args.wls_lambda, args.wls_sigma)
                t_lever = time.perf_counter() - t0
            elif args.lever == "oracle":
                exact = np.where(np.isfinite(s.disparity), s.disparity, np.nan).astype(np.float32)
                d = refine_disparity(left, right, exact, s.head_box,
                                     dataclasses.replace(settings, refine_window=args.window))
                t_lever = time.perf_counter() - t0
            else:
                t1 = time.perf_counter()
                d = compute_disparity(left, right, settings=settings).disparity
                t2 = time.perf_counter()
                if args.lever == "refine-lk":
                    d = refine_lk(left, right, d, s.head_box, args.window)
                t_lever = (t1 - t0) + (time.perf_counter() - t2)
            added += t_lever
            pairs += 1
            z = depth_from_disparity(d, ds.rig)
            ps = extract_pattern(s.left, z, s.head_box, "depth")[0]
            pe = extract_pattern(s.left, s.depth, s.head_box, "depth")[0]
            rows.append({**pattern_error(ps, pe), **depth_noise(z, s.depth, s.mask)})
            m = s.mask & np.isfinite(d) & np.isfinite(s.disparity)
            disparity_errors.append(np.abs(d - s.disparity)[m])

    def mean(key):
        v = np.array([r[key] for r in rows], dtype=np.float64)
        return float(np.nanmedian(v) if key == "noise" else np.nanmean(v))

    note = " (the whole filtered match)" if args.lever == "wls" else ""
    print(f"lever {args.lever}, {pairs} pairs: pattern {mean('pattern'):.2f} mm (offset {mean('offset'):+.2f}, "
          f"shape {mean('shape'):.2f}), noise {mean('noise'):.2f} mm, valid {mean('valid'):.3f}, "
          f"median |disparity error| {np.median(np.concatenate(disparity_errors)):.3f} px; "
          f"lever time {1e3 * added / max(pairs, 1):.1f} ms a pair{note}")


if __name__ == "__main__":
    main()
