"""The ``patterns`` command: rendered pairs to pattern datasets."""

from __future__ import annotations

import argparse
import os

from stereohead.errors import UserError


def _int_or_off(text: str) -> int | None:
    return None if text.lower() in ("off", "none") else int(text)


def on_off(text: str) -> bool:
    """A flag's on / off (also yes / no, true / false) as a bool; anything else is argparse's error."""
    if text.lower() not in ("on", "off", "yes", "no", "true", "false"):
        raise argparse.ArgumentTypeError(f"expected on or off, not {text!r}")
    return text.lower() in ("on", "yes", "true")


STEREO_FLAGS = {
    # flag: (StereoSettings field, type, help); unset flags keep StereoSettings' defaults
    "--stereo-method": ("method", str, "disparity matcher: sgbm or bm"),
    "--max-disparity": ("max_disparity", int, "disparity search range in pixels (rounded up to a multiple of 16; "
                                              "default: depths down to 1.2 m for the dataset's rig)"),
    "--block-size": ("block_size", int, "odd matching block size in pixels"),
    "--sgbm-mode": ("sgbm_mode", str, "SGBM paths: 3way, sgbm, hh or hh4"),
    "--p1": ("p1", int, "SGBM penalty of a 1 px disparity step (default 8 * channels * block_size**2)"),
    "--p2": ("p2", int, "SGBM penalty of larger disparity steps (default 32 * channels * block_size**2)"),
    "--uniqueness": ("uniqueness", int, "uniqueness ratio in percent"),
    "--speckle-window": ("speckle_window", int, "speckle filter blob size in pixels, 0 = off"),
    "--speckle-range": ("speckle_range", int, "disparity variation within a speckle blob, pixels"),
    "--lr-tolerance": ("lr_tolerance", _int_or_off, "left-right consistency tolerance in pixels, or off"),
    "--stereo-colour": ("use_colour", on_off, "match RGB instead of gray (SGBM): on or off"),
    "--fill-invalid": ("fill_invalid", on_off, "fill invalid disparities along scanlines: on or off"),
    "--texture-sigma": ("texture_sigma", float, "gray-level std at which the texture confidence is 0.5"),
    "--match-border": ("match_border", on_off, "also match the left band the search range leaves: on or off"),
    "--refine-window": ("refine_window", int, "window (odd, px) of the sub-pixel refinement in the head box, 0 = off"),
    "--refine-method": ("refine_method", str, "sub-pixel refinement: plane (iterated, the default) or step "
                                              "(one plain step, the earlier default)"),
}


def _add_patterns(sub) -> None:
    from stereohead.frontend.aim import AIMS, DEFAULT_AIM
    from stereohead.frontend.pattern import ANCHORS, DEFAULT_ANCHOR

    p = sub.add_parser(
        "patterns", help="build the pose networks' pattern dataset from a rendered dataset",
        description="Run the estimator's stereo on every rendered pair, crop the head (ground-truth box or "
                    "detector) and store 32x24 depth+gray patterns with the labels; resumable.")
    p.add_argument("dataset", help="rendered dataset folder")
    p.add_argument("--out", default=None,
                   help="pattern dataset folder (default: DATASET-patterns-truth for --crop truth, "
                        "DATASET-patterns-DETECTOR for --crop detector, next to DATASET)")
    p.add_argument("--crop", choices=("truth", "detector", "jitter"), default="truth",
                   help="head box from the rendered mask (truth), from the head detector (full frames only), or "
                        "the rendered box moved and scaled by the detector's measured error (jitter: for "
                        "--window head renders); default truth")
    p.add_argument("--box-errors", default=None, metavar="FILE",
                   help="for --crop jitter: box errors measured by 'stereohead box-errors' (default: the shipped "
                        "measurement of the disparity detector on renders of training people)")
    p.add_argument("--detector", default="disparity",
                   help="detection method for --crop detector: disparity or skin (default disparity)")
    p.add_argument("--anchor", default=DEFAULT_ANCHOR, choices=ANCHORS,
                   help="where the depth channel is 1: median (0.10 m in front of the head's median depth; the "
                        "default, least moved by stereo noise), percentile (the nose tip, the paper's), "
                        "nearest-cell or fit (the nearest cell of the pattern, smoothed or fitted); a model "
                        "trained on the patterns makes its estimator use the same")
    p.add_argument("--aim", default=DEFAULT_AIM, choices=AIMS,
                   help="the patterns' frame: camera (the crop as the camera sees it, the default) or head (the "
                        "view of a virtual camera aimed at the head, poses against it; the estimator of a model "
                        "trained on them takes the same view and turns its poses back to the camera's frame)")
    p.add_argument("--depth", default="stereo", choices=("stereo", "exact"),
                   help="the pattern's depth: stereo (the estimator's, the default) or exact (the renderer's, in "
                        "the same crop: to measure what stereo costs; no camera gives it)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: the number of CPU cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    metavars = {int: "N", float: "X", str: "NAME", _int_or_off: "N|off", on_off: "on|off"}
    for flag, (name, kind, help_text) in STEREO_FLAGS.items():
        p.add_argument(flag, dest=f"stereo_{name}", type=kind, default=argparse.SUPPRESS, metavar=metavars[kind],
                       help=help_text)
    p.set_defaults(func=_cmd_patterns)


def _cmd_patterns(args) -> int:
    from stereohead.frontend.detect import DETECTORS
    from stereohead.patterns.build import build_patterns

    if args.detector not in DETECTORS:
        raise UserError(f"unknown detector {args.detector!r}; choose one of {', '.join(DETECTORS)}")

    given = {name: getattr(args, f"stereo_{name}") for name, _k, _h in STEREO_FLAGS.values()
             if hasattr(args, f"stereo_{name}")}
    suffix = {"truth": "truth", "jitter": "jitter"}.get(args.crop, args.detector)
    out = args.out or f"{args.dataset.rstrip('/')}-patterns-{suffix}"
    stats = build_patterns(args.dataset, out, crop=args.crop, stereo=given, detector=args.detector,
                           box_errors=args.box_errors, anchor=args.anchor, depth=args.depth, aim=args.aim,
                           workers=args.workers,
                           progress=not args.quiet)
    print(f"{out}: {stats['patterns']} patterns ({stats['skipped']} already there, {stats['written']} built "
          f"in {stats['seconds']:.1f} s); detected {stats['detected']} ({stats['detected_share']:.1%})")
    if stats["written"]:
        print(f"throughput {stats['pairs_per_second']:.1f} pairs/s")
    if stats["preview"]:
        print(f"preview: {stats['preview']}")
    return 0


def _add_box_errors(sub) -> None:
    p = sub.add_parser(
        "box-errors", help="measure the head detector's box error on full-frame renders",
        description="Run the front end's detector on full-frame rendered datasets (of training people) and "
                    "write its box errors against the rendered boxes, for 'stereohead patterns --crop jitter'.")
    p.add_argument("datasets", nargs="+", help="full-frame rendered dataset folders")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--detector", default="disparity", help="detection method: disparity or skin (default disparity)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_box_errors)


def _cmd_box_errors(args) -> int:
    import dataclasses
    import shlex
    import sys

    from stereohead.frontend.detect import DETECTORS
    from stereohead.patterns.build import measure_box_errors

    if args.detector not in DETECTORS:
        raise UserError(f"unknown detector {args.detector!r}; choose one of {', '.join(DETECTORS)}")
    errors = measure_box_errors(args.datasets, args.detector, progress=not args.quiet)
    errors = dataclasses.replace(errors, command="stereohead " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    errors.save(args.out)
    summary = errors.summary()
    print(f"{args.out}: {errors.found} boxes of {errors.heads} heads ({summary['found_share']:.1%} found on their "
          f"head); centre error median {summary['centre_x_median']:.3f} / {summary['centre_y_median']:.3f} of the "
          f"width / height, size log ratio median {summary['log_width_median']:.3f} / "
          f"{summary['log_height_median']:.3f}")
    return 0


def add_commands(sub) -> None:
    """``patterns`` and ``box-errors`` on the subparsers ``sub``."""
    _add_patterns(sub)
    _add_box_errors(sub)
