"""Rendering commands: ``render``, ``preview`` and ``bench render``."""

from __future__ import annotations

import os
import time

from stereohead.cli.patterns import on_off
from stereohead.errors import UserError
from stereohead.rig import DEFAULT_BASELINE_M, DEFAULT_FOCAL_LENGTH_MM, DEFAULT_SENSOR_WIDTH_MM, DEFAULT_SIZE

RENDER_FLAGS = {
    # flag: (config field, help); the rig's defaults are stereohead.rig's figures, which the renderer uses too
    "--seed": ("seed", "dataset seed: sample i depends only on (settings, seed, i)"),
    "--lighting": ("lighting", "comma-separated lighting presets, e.g. daylight,neon,side-lamp"),
    "--lux": ("lux", "illuminance at the face in lux; a comma-separated list is sampled uniformly (e.g. 230,110,35)"),
    "--scenario": ("scenario", "comma-separated scenarios: portrait, robot, studio, desk"),
    "--distance": ("distance", "camera-to-head band LO:HI in metres for every scenario, e.g. 0.5:0.7 "
                               "(default: the scenario's: portrait 1.7:2.3, robot 2.5:4.5, studio 1.5:4, "
                               "desk 0.4:1.2)"),
    "--resolution": ("resolution", f"image size WIDTHxHEIGHT (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; "
                                   "the paper's 640x480)"),
    "--spp": ("spp", "samples per pixel"),
    "--max-depth": ("max_depth", "path length of the path tracer"),
    "--emitter-samples": ("emitter_samples", "light samples per camera sample (Mitsuba's direct integrator, "
                                             "max-depth 2): less render noise than more spp for the time"),
    "--identities": ("identities", "identity ids lo:hi (hi exclusive), e.g. 0:80 for training, 80:100 for new users"),
    "--sampler": ("sampler", "pose sampler: random, grid, sequence (looking around a room), glances (at a "
                             "desk or a wheel: mostly ahead, glances away) or natural (looking around, the head "
                             "turning its measured share of each look, the eyes the rest)"),
    "--sequence-length": ("sequence_length", "frames per sequence for --sampler sequence, glances or natural"),
    "--frame-rate": ("frame_rate", "frames per second of --sampler sequence, glances or natural (default 25); "
                                   "lower spreads the frames over a longer stretch of looking around"),
    "--grid-steps": ("grid_steps", "pan,tilt,roll steps in degrees for --sampler grid"),
    "--pan": ("pan", "pan range lo:hi in degrees (default -90:90)"),
    "--tilt": ("tilt", "tilt range lo:hi in degrees (default -40:40)"),
    "--roll": ("roll", "roll range lo:hi in degrees (default -20:20)"),
    "--baseline": ("baseline", f"stereo baseline in metres (default {DEFAULT_BASELINE_M:g})"),
    "--rig-orientation": ("rig_orientation", "horizontal or vertical baseline"),
    "--focal-length": ("focal_length_mm", f"lens focal length in mm (default {DEFAULT_FOCAL_LENGTH_MM:g})"),
    "--sensor-width": ("sensor_width_mm", f"active sensor width in mm (default {DEFAULT_SENSOR_WIDTH_MM:g})"),
    "--rig": ("rig_file", "rig file (stereohead calibrate, rig convert): render through that camera's rectified "
                          "geometry (size, focal length, principal point, baseline, orientation) instead of "
                          "--resolution, --focal-length, --sensor-width, --baseline and --rig-orientation"),
    "--camera-height": ("camera_height", "camera height above the floor in metres (default: the scenario's)"),
    "--camera-tilt": ("camera_tilt", "camera tilt in degrees, > 0 looks down (default: the scenario's)"),
    "--orbit": ("orbit", "degrees by which the rig is moved about the vertical through the head, person, room and "
                         "light staying: the same scenes seen by a second rig of a camera set (default 0)"),
    "--window": ("window", "head: render only each sample's head window of both views (the head, the matcher's "
                           "search range and margin; same camera, labels and depth), for training sets; "
                           "default: full frames"),
    "--denoise": ("denoise", "oidn: Intel Open Image Denoise on each view's rendered radiance (with the albedo and "
                             "normals) before the sensor model; default: none"),
    "--sensor-noise": ("sensor_noise", "on (default): the sensor adds shot and read noise; off: it adds none "
                                       "(the renderer's own noise stays), to measure what the camera's costs"),
    "--camera": ("camera", "camera model: ideal (the sensor model alone, default; the shipped model's renders) or "
                           "real (colour casts, response curves, vignetting, blur, JPEG, a calibration's residual "
                           "and face-weighted exposure drawn per sample; ranges in the config's "
                           "[render.camera_ranges] table)"),
    "--head-detail": ("head_detail", "head model detail: full or test (small, fast)"),
    "--body": ("body", "whole: the whole person, seated or standing (default); bust: head and shoulders only"),
    "--hands-near-face": ("hands_near_face", "share of samples with one hand at the face (chin, ear, cheek, "
                                             "hair); 0 turns it off (default 0.15)"),
    "--lighting-file": ("lighting_file", "TOML file with extra or overriding lighting presets"),
    "--variant": ("variant", "Mitsuba variant (default: cuda_ad_rgb on a GPU, else llvm_ad_rgb)"),
    "--shard-size": ("shard_size", "samples per shard file"),
    "--workers": ("workers", "worker processes of the local backend"),
    "--threads": ("threads", "Dr.Jit threads per worker (local default: the cores shared among the workers; "
                             "ray default 1, and each shard task asks Ray for that many CPUs)"),
    "--backend": ("backend", "local: worker processes on this machine; ray: shards as tasks on a Ray cluster "
                             "(pip install 'stereohead[ray]')"),
    "--address": ("address", "Ray cluster to join: auto or HOST:PORT (default: start a local Ray instance)"),
}


_INT_FIELDS = {"seed", "spp", "max_depth", "emitter_samples", "sequence_length", "shard_size", "workers", "threads"}


_FLOAT_FIELDS = {"frame_rate", "baseline", "focal_length_mm", "sensor_width_mm", "camera_height", "camera_tilt",
                 "hands_near_face", "orbit"}


_ON_OFF_FIELDS = {"sensor_noise"}


def _add_render(sub) -> None:
    p = sub.add_parser("render", help="render a labelled stereo dataset",
                       description="Render labelled stereo pairs of heads into a sharded, resumable dataset.")
    p.add_argument("--n", type=int, default=None, help="number of samples (default 200)")
    p.add_argument("--out", default=None, help="dataset folder (default data/renders)")
    p.add_argument("--config", default=None, help="TOML file with render settings ([render] table); flags override it")
    p.add_argument("--spectral", action="store_true", default=None, help="use a spectral Mitsuba variant")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    for flag, (name, help_text) in RENDER_FLAGS.items():
        kind = (int if name in _INT_FIELDS else float if name in _FLOAT_FIELDS
                else on_off if name in _ON_OFF_FIELDS else str)
        p.add_argument(flag, dest=name, type=kind, default=None, help=help_text)
    p.set_defaults(func=_cmd_render)


def _cmd_render(args) -> int:
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    overrides = {name: getattr(args, name) for _, (name, _h) in RENDER_FLAGS.items()}
    overrides.update(n=args.n, out=args.out, spectral=args.spectral)
    config = load_config(args.config, **overrides)
    t0 = time.perf_counter()
    stats = render_dataset(config, progress=not args.quiet)
    wall = time.perf_counter() - t0
    done = stats["rendered"]
    print(f"{config.out}: {config.n} samples ({stats['skipped']} already there, {done} rendered in {wall:.1f} s)")
    if done:
        rate = done / wall
        print(f"throughput {rate:.2f} pairs/s; loop/mi.render time ratio "
              f"{stats['loop_seconds'] / max(stats['render_seconds'], 1e-9):.3f}; "
              f"projected time for --n 50000: {50000 / rate / 3600:.1f} h")
    return 0


_RUN_FLAGS = ("--workers", "--threads", "--backend", "--address")  # chosen per configuration by the bench


def _add_bench(sub) -> None:
    bench = sub.add_parser("bench", help="measurements of this machine (bench render)")
    group = bench.add_subparsers(dest="bench_command", required=True)
    p = group.add_parser(
        "render", help="pairs/s, mi.render share, peak memory and data size of each render backend and split",
        description="Render the same small dataset with each backend and worker split this machine can run "
                    "(local WORKERSxTHREADS splits of its cores, Ray local), each in a fresh process, and print "
                    "pairs/s, the share of time inside mi.render, peak RSS, bytes per pair and the projected time "
                    "for 50,000 pairs.")
    p.add_argument("--n", type=int, default=80, help="pairs per configuration (default 80)")
    p.add_argument("--cases", default=None, metavar="LIST",
                   help="configurations, e.g. 1x2,2x1,ray1 (WORKERSxTHREADS local, rayT: Ray tasks of T threads); "
                        "default: every local split of the cores, and ray1 where Ray is installed")
    p.add_argument("--frames", default="full,head", metavar="LIST",
                   help="full (whole frames) and/or head (--window head): each configuration is measured for each "
                        "(default full,head)")
    p.add_argument("--out", default=None, metavar="DIR", help="keep the datasets in DIR (default: a temporary folder)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as a JSON list to FILE")
    p.add_argument("--repeat", type=int, default=1, metavar="R",
                   help="rounds over all configurations, interleaved; figures are each one's medians (default 1)")
    p.add_argument("--config", default=None, help="TOML file with render settings ([render] table); flags override it")
    for flag, (name, help_text) in RENDER_FLAGS.items():
        if flag not in _RUN_FLAGS:
            kind = int if name in _INT_FIELDS else float if name in _FLOAT_FIELDS else str
            p.add_argument(flag, dest=name, type=kind, default=10 if name == "shard_size" else None,
                           help=help_text + (" (default 10 here)" if name == "shard_size" else ""))
    p.set_defaults(func=_cmd_bench_render)


def _cmd_bench_render(args) -> int:
    import dataclasses
    import importlib.util
    import json

    from stereohead.render.bench import bench_render, default_cases, format_table, parse_cases
    from stereohead.render.config import load_config

    overrides = {name: getattr(args, name) for flag, (name, _h) in RENDER_FLAGS.items() if flag not in _RUN_FLAGS}
    config = load_config(args.config, n=args.n, **overrides)
    cases = parse_cases(args.cases) if args.cases else default_cases(ray=importlib.util.find_spec("ray") is not None)
    frames = [f.strip() for f in args.frames.split(",") if f.strip()]
    if not frames or any(f not in ("full", "head") for f in frames):
        raise UserError(f"--frames takes full and/or head, not {args.frames!r}")
    if overrides.get("window") is not None:
        raise UserError("bench render measures windows with --frames head, not --window")
    cases = [dataclasses.replace(c, window=None if f == "full" else f) for f in frames for c in cases]
    print(f"{config.n} pairs per configuration, {config.resolution[0]}x{config.resolution[1]}, {config.spp} spp, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start", flush=True)
    results = bench_render(config, cases, scratch=args.out, repeat=args.repeat,
                           progress=lambda r: print(f"  {r['name']}: {r['pairs_per_s']:.2f} pairs/s, load average "
                                                    f"{os.getloadavg()[0]:.2f}", flush=True))
    print(format_table(results))
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
        print(f"wrote {args.json}")
    return 0


def _add_preview(sub) -> None:
    p = sub.add_parser("preview", help="write a PNG contact sheet of a dataset")
    p.add_argument("path", help="dataset folder")
    p.add_argument("--out", default=None, help="PNG file (default DIR/preview.png)")
    p.add_argument("--n", type=int, default=8, help="number of samples shown")
    p.set_defaults(func=_cmd_preview)


def _cmd_preview(args) -> int:
    from stereohead.render.preview import preview

    print(preview(args.path, args.out, n=args.n))
    return 0


def add_commands(sub) -> None:
    """``render``, ``preview`` and ``bench`` on the subparsers ``sub``."""
    _add_render(sub)
    _add_preview(sub)
    _add_bench(sub)
