"""The renderer's own noise on the face against the simulated camera's, per lux, for render settings.

Usage::

    python benchmarks/render_noise.py --n 12 --case spp=16 --case spp=16,denoise=oidn --case spp=64
    python benchmarks/render_noise.py --n 12 --full --case spp=16          # full frames instead of windows

For ``--n`` head windows of unseen people (portrait 640x480, the three presets, each at
230, 110 and 35 lux) every case renders the sample's linear radiance; a reference renders
it at ``--reference-spp`` (a quarter of the 16-spp noise at 256). Both go through the
sensor's exposure, white balance, tone curve and quantisation without the sensor's noise,
and the render noise is the standard deviation of their left-image gray difference on the
head mask, in 8-bit levels (DN). The camera's noise is that of two captures of the
reference with independent sensor noise (their difference's std over sqrt 2). The time is
seconds per pair of ``Worker.render_sample`` (layout, rendering, denoising, ground truth,
sensor), one process on this machine's cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import defaultdict

import numpy as np

from stereohead.render.config import RenderConfig, parse_resolution
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import resolved_config
from stereohead.render.sensor import LUMA, SensorModel, capture
from stereohead.render.worker import Worker

LUX = (230.0, 110.0, 35.0)


def gray(radiance: np.ndarray, exposure, model: SensorModel, rng=None) -> np.ndarray:
    """The gray levels (DN) the sensor makes of ``radiance``; ``rng=None``: without its noise."""
    return capture(radiance, exposure, model, rng).astype(np.float64) @ LUMA


def parse_case(text: str) -> dict:
    out = {}
    for item in text.split(","):
        key, _, value = item.partition("=")
        out[key] = int(value) if value.isdigit() else value
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=12, help="samples per lux")
    ap.add_argument("--case", action="append", default=[], help="render settings, e.g. spp=16,denoise=oidn")
    ap.add_argument("--reference-spp", type=int, default=256)
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--full", action="store_true", help="full frames instead of head windows")
    args = ap.parse_args()
    cases = [parse_case(c) for c in (args.case or ["spp=16"])]
    base = RenderConfig(resolution=parse_resolution(args.resolution), identities=(80, 100), seed=11,
                        window=None if args.full else "head")
    model = SensorModel()
    rows = []
    camera: dict[float, list] = defaultdict(list)
    mi = None
    references = {}
    for lux in LUX:
        config = resolved_config(base.replace(lux=[lux], spp=args.reference_spp))
        mi = mi or load_mitsuba(config.variant)
        reference_worker = Worker(config, mi)
        for i in range(args.n):
            spec = sample_spec(config, i)
            sample = reference_worker.render_sample(spec)
            left, _, exposure = reference_worker.last_radiance
            references[(lux, i)] = (spec, sample["mask"], gray(left, exposure, model), exposure)
            a = gray(left, exposure, model, np.random.default_rng(1))
            b = gray(left, exposure, model, np.random.default_rng(2))
            camera[lux].append(float(np.std((a - b)[sample["mask"]]) / np.sqrt(2)))
    for case in cases:
        per_lux, seconds = defaultdict(list), 0.0
        for lux in LUX:
            worker = Worker(resolved_config(base.replace(lux=[lux], **case)), mi)
            worker.render_sample(dataclasses.replace(references[(lux, 0)][0], index=10**6))  # compile first
            for i in range(args.n):
                spec, mask, reference, exposure = references[(lux, i)]
                t = time.perf_counter()
                worker.render_sample(spec)
                seconds += time.perf_counter() - t
                left, _, _ = worker.last_radiance
                per_lux[lux].append(float(np.std((gray(left, exposure, model) - reference)[mask])))
        rows.append((case, {lux: float(np.mean(v)) for lux, v in per_lux.items()}, seconds / (args.n * len(LUX))))
    print(f"{args.n} samples per lux, {'full frames' if args.full else 'head windows'} at {args.resolution}; "
          f"gray std on the head, DN (8-bit)")
    print("| render | " + " | ".join(f"{lux:.0f} lux" for lux in LUX) + " | s a pair |")
    print("|---|" + "---|" * len(LUX) + "---|")
    print("| the camera's own noise | " + " | ".join(f"{np.mean(camera[lux]):.2f}" for lux in LUX) + " | |")
    for case, noise, per_pair in rows:
        name = ", ".join(f"{k} {v}" for k, v in case.items())
        print(f"| {name} | " + " | ".join(f"{noise[lux]:.2f}" for lux in LUX) + f" | {per_pair:.2f} |")


if __name__ == "__main__":
    main()
