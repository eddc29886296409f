"""The ``stereohead`` command line: a thin layer over the package's functions."""

from __future__ import annotations

import argparse
import sys
import time

RENDER_FLAGS = {
    # flag: (config field, help)
    "--seed": ("seed", "dataset seed: sample i depends only on (settings, seed, i)"),
    "--lighting": ("lighting", "comma-separated lighting presets, e.g. daylight,neon,side-lamp"),
    "--lux": ("lux", "illuminance at the face in lux; a comma-separated list is sampled uniformly (e.g. 230,110,35)"),
    "--scenario": ("scenario", "comma-separated scenarios: portrait, robot, studio"),
    "--resolution": ("resolution", "image size WIDTHxHEIGHT (320x240; 640x480)"),
    "--spp": ("spp", "samples per pixel"),
    "--max-depth": ("max_depth", "path length of the path tracer"),
    "--identities": ("identities", "identity ids lo:hi (hi exclusive), e.g. 0:80 for training, 80:100 for new users"),
    "--sampler": ("sampler", "pose sampler: random, grid or sequence"),
    "--sequence-length": ("sequence_length", "frames per sequence for --sampler sequence"),
    "--grid-steps": ("grid_steps", "pan,tilt,roll steps in degrees for --sampler grid"),
    "--pan": ("pan", "pan range lo:hi in degrees (default -90:90)"),
    "--tilt": ("tilt", "tilt range lo:hi in degrees (default -40:40)"),
    "--roll": ("roll", "roll range lo:hi in degrees (default -20:20)"),
    "--baseline": ("baseline", "stereo baseline in metres (default 0.09)"),
    "--rig-orientation": ("rig_orientation", "horizontal or vertical baseline"),
    "--focal-length": ("focal_length_mm", "lens focal length in mm (default 6)"),
    "--sensor-width": ("sensor_width_mm", "active sensor width in mm (default 6.66)"),
    "--camera-height": ("camera_height", "camera height above the floor in metres (default: the scenario's)"),
    "--camera-tilt": ("camera_tilt", "camera tilt in degrees, > 0 looks down (default: the scenario's)"),
    "--head-detail": ("head_detail", "head model detail: full or test (small, fast)"),
    "--lighting-file": ("lighting_file", "TOML file with extra or overriding lighting presets"),
    "--variant": ("variant", "Mitsuba variant (default: cuda_ad_rgb on a GPU, else llvm_ad_rgb)"),
    "--shard-size": ("shard_size", "samples per shard file"),
    "--workers": ("workers", "worker processes"),
}
_INT_FIELDS = {"seed", "spp", "max_depth", "sequence_length", "shard_size", "workers"}
_FLOAT_FIELDS = {"baseline", "focal_length_mm", "sensor_width_mm", "camera_height", "camera_tilt"}


def _add_render(sub) -> None:
    p = sub.add_parser("render", help="render a labelled stereo dataset",
                       description="Render labelled stereo pairs of heads into a sharded, resumable dataset.")
    p.add_argument("--n", type=int, default=None, help="number of samples (default 200)")
    p.add_argument("--out", default=None, help="dataset folder (default data/renders)")
    p.add_argument("--config", default=None, help="TOML file with render settings ([render] table); flags override it")
    p.add_argument("--spectral", action="store_true", default=None, help="use a spectral Mitsuba variant")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    for flag, (name, help_text) in RENDER_FLAGS.items():
        kind = int if name in _INT_FIELDS else float if name in _FLOAT_FIELDS else str
        p.add_argument(flag, dest=name, type=kind, default=None, help=help_text)
    p.set_defaults(func=_cmd_render)


def _cmd_render(args) -> int:
    from .render.config import load_config
    from .render.runner import render_dataset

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


def _add_preview(sub) -> None:
    p = sub.add_parser("preview", help="write a PNG contact sheet of a dataset")
    p.add_argument("path", help="dataset folder")
    p.add_argument("--out", default=None, help="PNG file (default DIR/preview.png)")
    p.add_argument("--n", type=int, default=8, help="number of samples shown")
    p.set_defaults(func=_cmd_preview)


def _cmd_preview(args) -> int:
    from .render.preview import preview

    print(preview(args.path, args.out, n=args.n))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stereohead", description="Synthetic stereo head-pose data and estimation.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_render(sub)
    _add_preview(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .render.dataset import DatasetMismatchError
    from .render.mitsuba_env import MitsubaUnavailableError

    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, NotADirectoryError, DatasetMismatchError, MitsubaUnavailableError) as exc:
        print(f"stereohead {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
