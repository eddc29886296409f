"""What each camera effect costs per stereo pair, on rendered radiance (``camera = "real"``).

Usage::

    python benchmarks/camera_effects_cost.py --resolution 640x480 --repeat 30

Renders one portrait sample of an unseen person (full frame, the default 16 spp) to get
its two views' linear radiance, then times each effect of
:mod:`stereohead.render.camera_effects` on that pair at the top of its default range
(median of ``--repeat`` runs, one process, milliseconds per pair: both views where the
effect touches both), the ideal sensor's capture of the pair, and the whole drawn
camera (:func:`capture_real`) for comparison.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from stereohead.render import camera_effects as ce
from stereohead.render.config import RenderConfig, parse_resolution
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import resolved_config
from stereohead.render.sensor import SensorModel, auto_expose, capture, capture_pair, radiance_to_luminance_units
from stereohead.render.worker import Worker


def median_ms(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` in milliseconds over ``repeat`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    config = resolved_config(RenderConfig(resolution=parse_resolution(args.resolution), identities=(80, 100), seed=3))
    worker = Worker(config, load_mitsuba(config.variant))
    spec = sample_spec(config, 0)
    sample = worker.render_sample(spec)
    left, right, exposure = worker.last_radiance
    frame = (left.shape[1], left.shape[0])
    ys, xs = np.nonzero(sample["mask"])
    box = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    model, sensor = ce.CameraModel(), SensorModel()
    top = {f: getattr(model, f)[1] for f in ("vignetting", "defocus_px", "motion_px", "row_offset_px",
                                              "rotation_deg", "face_weight")}
    scale = ce.blur_scale(frame)
    u8_left, u8_right, _ = capture_pair(left, right, sensor, np.random.default_rng(0), exposure)
    quality = int(round(np.mean(model.jpeg_quality)))
    nits = radiance_to_luminance_units(left)
    lut = ce.response_lut(model.gamma[1], model.contrast[1])
    worst = ce.CameraEffects(warmth=model.warmth[1], tint=model.tint[1], vignetting=top["vignetting"],
                             gamma=model.gamma[1], contrast=model.contrast[1], defocus_left_px=top["defocus_px"],
                             defocus_right_px=top["defocus_px"], motion_px=top["motion_px"], motion_angle_deg=30.0,
                             jpeg_quality=quality, row_offset_px=top["row_offset_px"],
                             rotation_deg=top["rotation_deg"], face_weight=top["face_weight"])
    cases = {
        "ideal sensor (capture_pair, exposure given)": lambda: capture_pair(left, right, sensor,
                                                                            np.random.default_rng(0), exposure),
        "auto exposure, whole frame": lambda: auto_expose(nits, sensor),
        "auto exposure, face-weighted": lambda: auto_expose(nits, sensor, face_box=box,
                                                            face_weight=top["face_weight"]),
        "vignetting (one gain map, both views)": lambda: [v * g for g in [ce.vignette_gain(
            left.shape[:2], top["vignetting"], frame)[..., None]] for v in (left, right)],
        "defocus (both views)": lambda: [ce.defocus(v, top["defocus_px"] * scale) for v in (left, right)],
        "motion blur (both views)": lambda: [ce.motion_blur(v, top["motion_px"] * scale, 30.0) for v in (left, right)],
        "calibration residual (second view)": lambda: ce.calibration_residual(right, top["row_offset_px"],
                                                                              top["rotation_deg"], frame),
        "response curve (building its table)": lambda: ce.response_lut(model.gamma[1], model.contrast[1]),
        "capture through it (both views)": lambda: [capture(v, exposure, sensor, rng, lut=lut) for rng in [
            np.random.default_rng(0)] for v in (left, right)],
        "colour cast (gains)": lambda: ce.cast_gains(model.warmth[1], model.tint[1]),
        f"JPEG q{quality} (both views)": lambda: [ce.jpeg(v, quality) for v in (u8_left, u8_right)],
        "whole drawn camera (capture_real, metering included)": lambda: ce.capture_real(
            left, right, worst, sensor, np.random.default_rng(0), frame, face_box=box),
    }
    rows = {name: median_ms(fn, args.repeat) for name, fn in cases.items()}
    width = max(map(len, rows))
    print(f"{frame[0]}x{frame[1]} pair, median of {args.repeat}, ms per pair:")
    for name, ms in rows.items():
        print(f"  {name:<{width}}  {ms:8.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"resolution": list(frame), "repeat": args.repeat, "ms_per_pair": rows}, f, indent=2)


if __name__ == "__main__":
    main()
