"""Depth quality on head pixels: the depth pattern and the head depth from stereo against exact depth.

Usage::

    stereohead render --n 40 --identities 80:90 --resolution 640x480 --lux 230,110,35 --seed 11 --out V640
    python benchmarks/depth_quality.py V640 [V320 ...] [--set block_size=7 --set sgbm_mode=hh]
    python benchmarks/depth_quality.py V640 --anchor percentile --set refine_window=0 --set max_disparity=64  # before
    python benchmarks/depth_quality.py SEQ --fuse 5          # a --sampler sequence dataset

For every rendered pair the estimator's stereo (:func:`stereohead.frontend.stereo.compute_disparity`
with the front end's default settings for the dataset's rig,
:meth:`~stereohead.frontend.stereo.StereoSettings.for_rig`, changed by ``--set``) gives a depth map; the
benchmark compares it with the renderer's exact depth:

``pattern``
    The depth pattern (:func:`stereohead.frontend.pattern.extract_pattern`, ground-truth head
    box) from stereo depth against the one from exact depth, same box and anchor: mean
    absolute difference over the cells that are head in both, in mm
    (``HEAD_DEPTH_RANGE_M`` x the channel difference). ``offset`` is the median signed
    difference (what a better anchor can remove), ``shape`` the mean absolute difference
    left once it is removed; ``miss`` / ``extra`` the share of exact head cells without
    stereo head / of stereo head cells that are not head in the exact pattern.
``noise``
    Median absolute deviation of stereo minus exact depth on the head pixels (mask)
    that have a stereo depth, in mm; ``valid`` the share of head pixels with one.

With ``--fuse N`` the stereo pattern of each frame is first passed through
:class:`stereohead.frontend.fusion.PatternFusion` (window ``N``) over the frames of its sequence,
in frame order, and compared with the exact pattern of that frame.

Rows: per resolution, scenario, lighting and lux; then the mean over each resolution and
scenario. Pattern figures are means over samples, noise the median over samples.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.frontend.pattern import ANCHORS, DEFAULT_ANCHOR, HEAD_DEPTH_RANGE_M, extract_pattern
from stereohead.frontend.refine import refine_disparity
from stereohead.frontend.stereo import StereoSettings, compute_disparity, depth_from_disparity


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"none": None, "true": True, "false": False}.get(text.lower(), text)


def parse_settings(pairs: list[str]) -> dict:
    """StereoSettings fields from ``key=value`` strings (checked by building the settings once)."""
    known = StereoSettings().to_dict()
    d = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in known:
            raise SystemExit(f"--set {pair!r}: expected KEY=VALUE with KEY one of {', '.join(known)}")
        d[key] = _value(value)
    try:
        StereoSettings(**{**known, **d})
    except ValueError as exc:
        raise SystemExit(f"--set: {exc}") from None
    return d


def pattern_error(stereo_pattern: np.ndarray, exact_pattern: np.ndarray) -> dict[str, float]:
    """Pattern comparison figures (mm and shares) of two (32, 24) depth channels."""
    ps, pe = stereo_pattern, exact_pattern
    hs, he = ps > 0, pe > 0
    both = hs & he
    out = {"miss": float((he & ~hs).sum() / max(he.sum(), 1)), "extra": float((hs & ~he).sum() / max(hs.sum(), 1))}
    if not both.any():
        return {**out, "pattern": np.nan, "offset": np.nan, "shape": np.nan}
    diff = (pe[both] - ps[both]) * HEAD_DEPTH_RANGE_M * 1e3  # mm, > 0: stereo farther
    offset = float(np.median(diff))
    return {**out, "pattern": float(np.abs(diff).mean()), "offset": offset,
            "shape": float(np.abs(diff - offset).mean())}


def depth_noise(stereo_depth: np.ndarray, exact_depth: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Median absolute deviation (mm) of stereo minus exact depth on head pixels, and their valid share."""
    head = mask & np.isfinite(exact_depth)
    ok = head & np.isfinite(stereo_depth)
    if not ok.any():
        return {"noise": np.nan, "valid": 0.0}
    err = (stereo_depth[ok] - exact_depth[ok]).astype(np.float64) * 1e3
    return {"noise": float(np.median(np.abs(err - np.median(err)))), "valid": float(ok.sum() / max(head.sum(), 1))}


def evaluate(paths: list[str], overrides: dict, anchor: str, fuse: int = 1,
             limit: int | None = None) -> tuple[dict, float]:
    """Per-sample figures grouped by (resolution, scenario, lighting, lux); and seconds per pair.

    ``overrides``: StereoSettings fields on top of ``StereoSettings.for_rig(rig)`` of each dataset.
    """
    from stereohead.frontend.fusion import PatternFusion

    groups: dict[tuple, list[dict]] = defaultdict(list)
    seconds, pairs = 0.0, 0
    for path in paths:
        ds = open_dataset(path)
        settings = StereoSettings.for_rig(ds.rig, **overrides)
        count = len(ds) if limit is None else min(limit, len(ds))
        samples = sorted(range(count), key=lambda i: (ds[i].sequence, ds[i].frame)) if fuse > 1 else range(count)
        fusion = PatternFusion(fuse) if fuse > 1 else None
        sequence = None
        for i in samples:
            s = ds[i]
            if s.head_box[0] < 0:
                continue
            t0 = time.perf_counter()
            dmap = compute_disparity(s.left, s.right, settings=settings, orientation=ds.rig.orientation)
            d = refine_disparity(s.left, s.right, dmap.disparity, s.head_box, settings, ds.rig.orientation)
            z = depth_from_disparity(d, ds.rig)
            seconds += time.perf_counter() - t0
            pairs += 1
            ps = extract_pattern(s.left, z, s.head_box, "depth", anchor=anchor)[0]
            if fusion is not None:
                if s.sequence != sequence:
                    fusion.reset()
                    sequence = s.sequence
                ps = fusion.update(ps)
            pe = extract_pattern(s.left, s.depth, s.head_box, "depth", anchor=anchor)[0]
            key = (f"{ds.rig.width}x{ds.rig.height}", s.scenario, s.lighting, float(s.lux))
            groups[key].append({**pattern_error(ps, pe), **depth_noise(z, s.depth, s.mask)})
    return groups, seconds / max(pairs, 1)


_COLUMNS = ("pattern", "offset", "shape", "miss", "extra", "noise", "valid")


def summarise(rows: list[dict]) -> dict[str, float]:
    """Mean of each figure over samples (median for ``noise``), NaN-skipping."""
    out = {}
    for c in _COLUMNS:
        v = np.array([r[c] for r in rows], dtype=np.float64)
        v = v[np.isfinite(v)]
        out[c] = float(np.median(v) if c == "noise" else v.mean()) if v.size else float("nan")
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                    help="StereoSettings field on top of the defaults (repeatable)")
    ap.add_argument("--anchor", default=DEFAULT_ANCHOR, choices=ANCHORS, help="depth anchor of the pattern")
    ap.add_argument("--fuse", type=int, default=1, help="PatternFusion window over each sequence's frames")
    ap.add_argument("--limit", type=int, default=None, help="samples per dataset")
    ap.add_argument("--brief", action="store_true", help="only the per-resolution/scenario summary")
    args = ap.parse_args(argv)
    overrides = parse_settings(args.settings)
    groups, per_pair = evaluate(args.datasets, overrides, args.anchor, args.fuse, args.limit)
    print(f"settings {overrides or 'default for the rig'}, anchor {args.anchor}, fuse {args.fuse}; "
          f"stereo {1e3 * per_pair:.1f} ms a pair (compute_disparity + refine_disparity + depth)")
    header = (f"{'resolution':<11}{'scenario':<10}{'lighting':<10}{'lux':>5}{'n':>4}{'pattern':>9}{'offset':>8}"
              f"{'shape':>7}{'miss':>6}{'extra':>6}{'noise':>9}{'valid':>6}")
    print(header)

    def line(key, rows):
        f = summarise(rows)
        res, scen, light, lux = key
        lux = "" if lux is None else f"{lux:.0f}"
        print(f"{res:<11}{scen:<10}{light:<10}{lux:>5}{len(rows):>4}{f['pattern']:>7.2f}mm{f['offset']:>8.2f}"
              f"{f['shape']:>7.2f}{f['miss']:>6.3f}{f['extra']:>6.3f}{f['noise']:>7.2f}mm{f['valid']:>6.3f}")

    if not args.brief:
        for key in sorted(groups):
            line(key, groups[key])
    totals: dict[tuple, list[dict]] = defaultdict(list)
    for (res, scen, _, _), rows in groups.items():
        totals[(res, scen, "all", None)].extend(rows)
    for key in sorted(totals):
        line(key, totals[key])


if __name__ == "__main__":
    main()
