"""Head windows against full frames: the patterns of a window against those of its frame.

Usage::

    python benchmarks/window_agreement.py --n 50 [--resolution 640x480] [--margins 8,16,24] [--spp 16] [--camera real]

For ``--n`` samples of training people (portrait, the three presets, 230 / 110 / 35 lux)
it renders each sample three ways with :class:`stereohead.render.worker.Worker`: the full
frame, the same full frame with other render and sensor-noise seeds (the floor: two
captures of one scene differ by their noise), and the head window (``--window head``)
with each matcher margin of ``--margins``. Every capture goes through the pattern
builder's chain (the front end's matcher for the rig and band, refinement, pattern)
with the ground-truth box, and the benchmark reports, against the full frame's pattern:
the gray channel's mean absolute difference (pattern units, 0-1) and the depth channel's
in mm, over the cells that are head in both. A window that matches its frame as well as
a second capture of the frame does is as good as the frame. ``--camera real`` renders
all three through the same drawn camera (``render/camera_effects.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from stereohead.frontend.pattern import CHANNELS, HEAD_DEPTH_RANGE_M
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.stereo import compute_disparity
from stereohead.render.config import RenderConfig, parse_resolution
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import resolved_config
from stereohead.render.worker import Worker

GRAY, DEPTH = CHANNELS.index("gray"), CHANNELS.index("depth")


def pattern_of(frontend: FrontEnd, sample: dict, windowed: bool) -> np.ndarray:
    """The depth+gray pattern of a rendered sample dict, ground-truth box, as the pattern builder makes it."""
    from stereohead.data.renders import head_box_from_mask

    left, right = sample["left"], sample["right"]
    dmap = (compute_disparity(left, right, settings=frontend.stereo, orientation=frontend.rig.orientation)
            if windowed else frontend.disparity(left, right))
    return frontend.pattern_at(left, right, dmap, head_box_from_mask(sample["mask"]))[1]


def differences(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Gray mean absolute difference and depth mean absolute difference (mm) over cells head in both."""
    both = (a[DEPTH] > 0) & (b[DEPTH] > 0)
    gray = float(np.abs(a[GRAY] - b[GRAY]).mean())
    depth = float(np.abs(a[DEPTH] - b[DEPTH])[both].mean() * HEAD_DEPTH_RANGE_M * 1e3) if both.any() else np.nan
    return gray, depth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--margins", default="8,16,24", help="matcher margins (px) of the windows to compare")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--camera", default="ideal", help="camera model of the renders: ideal or real")
    args = ap.parse_args()
    config = resolved_config(RenderConfig(resolution=parse_resolution(args.resolution), identities=(0, 80),
                                          lux=[230.0, 110.0, 35.0], seed=args.seed, spp=args.spp, window="head",
                                          camera=args.camera))
    mi = load_mitsuba(config.variant)
    worker = Worker(config, mi)
    rig = config.rig()
    frontend = FrontEnd(rig, distance=config.distance_band())
    plans = {int(m): dataclasses.replace(config.window_plan(), margin_px=int(m)) for m in args.margins.split(",")}
    rows: dict[str, list] = {"second capture": [], **{f"window, margin {m} px": [] for m in plans}}
    pixels: dict[int, list] = {m: [] for m in plans}
    seconds: dict[str, float] = {"full": 0.0, **{f"window {m}": 0.0 for m in plans}}
    for i in range(args.n):
        spec = sample_spec(config, i)
        worker.window_plan = None
        t = time.perf_counter()
        full = worker.render_sample(spec)
        seconds["full"] += time.perf_counter() - t
        reference = pattern_of(frontend, full, False)
        other = worker.render_sample(dataclasses.replace(spec, render_seed=spec.render_seed + 1,
                                                         noise_seed=spec.noise_seed + 1))
        rows["second capture"].append(differences(reference, pattern_of(frontend, other, False)))
        for m, plan in plans.items():
            worker.window_plan = plan
            t = time.perf_counter()
            window = worker.render_sample(spec)
            seconds[f"window {m}"] += time.perf_counter() - t
            x0, y0, x1, y1 = window["window"]
            pixels[m].append((x1 - x0) * (y1 - y0))
            rows[f"window, margin {m} px"].append(differences(reference, pattern_of(frontend, window, True)))
        print(f"sample {i + 1}/{args.n}", flush=True)
    print(f"\n{args.n} samples at {args.resolution}, {args.spp} spp; against the full frame's pattern:")
    print("| capture | gray, mean abs. | depth, mm (mean; median) | window px (mean) | s a pair |")
    print("|---|---|---|---|---|")
    for name, values in rows.items():
        v = np.array(values)
        m = int(name.split()[-2]) if name.startswith("window") else None
        px = f"{np.mean(pixels[m]):.0f}" if m is not None else f"{rig.width * rig.height}"
        s = seconds[f"window {m}"] if m is not None else seconds["full"]
        print(f"| {name} | {np.nanmean(v[:, 0]):.4f} | {np.nanmean(v[:, 1]):.2f}; {np.nanmedian(v[:, 1]):.2f} | "
              f"{px} | {s / args.n:.2f} |")


if __name__ == "__main__":
    main()
