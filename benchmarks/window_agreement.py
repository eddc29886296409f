"""Head windows against full frames: the patterns of a window against those of its frame.

Usage::

    python benchmarks/window_agreement.py --n 50 [--resolution 640x480] [--margins 8,16,24] [--leads head,search]
        [--spp 16] [--camera real] [--scenario portrait,robot,studio,desk]

For ``--n`` samples of training people (``--scenario``, default portrait; the three presets,
230 / 110 / 35 lux) it renders each sample three ways with
:class:`stereohead.render.worker.Worker`: the full frame, the same full frame with other
render and sensor-noise seeds (the floor: two captures of one scene differ by their noise),
and the head window (``--window head``) with each matcher margin of ``--margins`` and each
lead of ``--leads`` (what the window holds beside the head: the head's own disparity, or
the matcher's whole search range; ``render/window.py``). Every capture goes through the pattern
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
    ap.add_argument("--leads", default="head", help="window leads to compare: head, search or both")
    ap.add_argument("--scenario", default="portrait", help="scenarios, comma-separated")
    args = ap.parse_args()
    config = resolved_config(RenderConfig(resolution=parse_resolution(args.resolution), identities=(0, 80),
                                          lux=[230.0, 110.0, 35.0], seed=args.seed, spp=args.spp, window="head",
                                          camera=args.camera, scenario=args.scenario.split(",")))
    mi = load_mitsuba(config.variant)
    worker = Worker(config, mi)
    rig = config.rig()
    frontend = FrontEnd(rig, distance=config.distance_band())
    plans = {f"window, lead {lead}, margin {m} px": dataclasses.replace(
        dataclasses.replace(config, window_lead=lead).window_plan(), margin_px=int(m))
        for lead in args.leads.split(",") for m in args.margins.split(",")}
    rows: dict[str, list] = {"second capture": [], **{name: [] for name in plans}}
    pixels: dict[str, list] = {name: [] for name in plans}
    seconds: dict[str, float] = {"second capture": 0.0, **{name: 0.0 for name in plans}}
    for i in range(args.n):
        spec = sample_spec(config, i)
        worker.window_plan = None
        t = time.perf_counter()
        full = worker.render_sample(spec)
        seconds["second capture"] += time.perf_counter() - t
        reference = pattern_of(frontend, full, False)
        other = worker.render_sample(dataclasses.replace(spec, render_seed=spec.render_seed + 1,
                                                         noise_seed=spec.noise_seed + 1))
        rows["second capture"].append((*differences(reference, pattern_of(frontend, other, False)), spec.scenario))
        for name, plan in plans.items():
            worker.window_plan = plan
            t = time.perf_counter()
            window = worker.render_sample(spec)
            seconds[name] += time.perf_counter() - t
            x0, y0, x1, y1 = window["window"]
            pixels[name].append((x1 - x0) * (y1 - y0))
            rows[name].append((*differences(reference, pattern_of(frontend, window, True)), spec.scenario))
        print(f"sample {i + 1}/{args.n}", flush=True)
    print(f"\n{args.n} samples at {args.resolution}, {args.spp} spp; against the full frame's pattern:")
    print("| capture | gray, mean abs. | depth, mm (mean; median) | window px (mean) | s a pair |")
    print("|---|---|---|---|---|")
    for name, values in rows.items():
        v = np.array([value[:2] for value in values], float)
        px = f"{np.mean(pixels[name]):.0f}" if name in pixels else f"{rig.width * rig.height}"
        s = seconds[name]
        print(f"| {name} | {np.nanmean(v[:, 0]):.4f} | {np.nanmean(v[:, 1]):.2f}; {np.nanmedian(v[:, 1]):.2f} | "
              f"{px} | {s / args.n:.2f} |")

    scenarios = sorted({value[2] for value in rows["second capture"]})
    if len(scenarios) > 1:
        print("\nBy scenario, gray mean abs. / depth mm (mean):")
        print("| capture | " + " | ".join(f"{sc} ({sum(v[2] == sc for v in rows['second capture'])})"
                                         for sc in scenarios) + " |")
        print("|---|" + "---|" * len(scenarios))
        for name, values in rows.items():
            cells = []
            for sc in scenarios:
                v = np.array([value[:2] for value in values if value[2] == sc], float)
                cells.append(f"{np.nanmean(v[:, 0]):.4f} / {np.nanmean(v[:, 1]):.2f}")
            print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
