"""The estimator's commands: ``estimate`` (pairs, cameras or videos in, poses out) and ``validate`` (the gate)."""

from __future__ import annotations

import sys
from pathlib import Path

from stereohead.cache import CACHE_ENV
from stereohead.errors import UserError

#: ``--track``: what each choice hands the estimator (None: its default, on with the filter).
TRACK_CHOICES = {"auto": None, "on": True, "off": False}


def _add_estimate(sub) -> None:
    from stereohead.frontend.detect import DEFAULT_DETECTOR, DETECTORS
    from stereohead.runtime.estimator import BACKENDS, METHODS

    p = sub.add_parser("estimate", help="estimate head poses from stereo pairs or cameras (a row per frame)",
                       description="Run the full estimator (disparity, head detection, pattern, pose network, "
                                   "Kalman filter) over stereo pairs: a rendered dataset, image files, cameras "
                                   "or videos. Camera and video runs need a model with a passing validation "
                                   "record (stereohead validate MODEL) unless --unvalidated.")
    p.add_argument("source", nargs="?", default=None, help="rendered dataset folder (its rig is used)")
    p.add_argument("--left", default=None, help="glob of left images, e.g. 'cam/left*.png' (with --right, --rig)")
    p.add_argument("--right", default=None, help="glob of right images, paired with --left in sorted order")
    p.add_argument("--camera", default=None, metavar="DEV[,DEV]",
                   help="live cameras: two devices left,right (e.g. 0,1), or one with --side-by-side; a device "
                        "is a number, a /dev path or a stream URL")
    p.add_argument("--side-by-side", action="store_true",
                   help="with --camera: one device delivering left and right side by side in each frame")
    p.add_argument("--video-pair", nargs=2, default=None, metavar=("LEFT", "RIGHT"), help="left and right video files")
    p.add_argument("--side-by-side-video", default=None, metavar="VIDEO",
                   help="one video file with left and right side by side")
    p.add_argument("--rig", default=None, help="rig file (stereohead rig JSON) or dataset folder whose rig to use; "
                                               "camera and video frames are rectified with its calibration")
    p.add_argument("--rectified", action="store_true",
                   help="camera/video frames are already rectified (renders, on-board rectification): "
                        "take them as they are")
    p.add_argument("--model", default=None, help="model folder (default: the recommended model that ships)")
    p.add_argument("--distance", default=None, metavar="LO:HI",
                   help="camera-to-head band in metres to search, e.g. 0.4:0.9 (default: the band the model "
                        "was validated for, else the one it was trained for)")
    p.add_argument("--unvalidated", action="store_true",
                   help="run a camera/video source with a model that has no passing validation record")
    p.add_argument("--method", choices=METHODS, default="network",
                   help="network: the pose network; cog: the second paper's centre-of-gravity yaw (pan only)")
    p.add_argument("--filter", choices=("kalman", "none"), default="kalman", help="Kalman filter over time")
    p.add_argument("--detector", choices=tuple(DETECTORS), default=DEFAULT_DETECTOR,
                   help=f"head detection method (default {DEFAULT_DETECTOR}; net: the head net learnt on renders)")
    p.add_argument("--track", choices=tuple(TRACK_CHOICES), default="auto",
                   help="follow the head in a window about it between full detections (faster): on, off, or "
                        "auto (default: on with the Kalman filter, i.e. for frames of one camera in order)")
    p.add_argument("--backend", choices=BACKENDS, default="auto", help="how the network runs (auto: onnxruntime)")
    p.add_argument("--no-align-rows", action="store_true",
                   help="match the pair as it comes, without measuring and undoing the rows' residual offset and "
                        "rotation a calibration leaves (docs/frontend.md)")
    p.add_argument("--out", default="poses.csv",
                   help="CSV file (default poses.csv); '-' (or a .jsonl file) streams JSON lines, one per frame")
    p.add_argument("--video", default=None, help="also write the annotated frames to this .mp4")
    p.add_argument("--view", choices=("rerun",), default=None,
                   help="live view in the Rerun viewer (pip install 'stereohead[view]')")
    p.add_argument("--view-save", default=None, metavar="F.rrd",
                   help="with --view rerun: save the view to this .rrd file instead of opening the viewer")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the sequence (filter and video; default: the video's own, else 25)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_estimate)


def _cmd_estimate(args) -> int:
    from stereohead.distance import check_distance
    from stereohead.frontend.pipeline import FrontEnd
    from stereohead.live.outputs import run_estimator
    from stereohead.live.select import InputChoice
    from stereohead.runtime.estimator import Estimator, as_rig, resolve_model_dir
    from stereohead.runtime.tracking import FilterSettings

    # the band by the one rule of `stereohead render --distance`, before any file, camera or model is opened
    band = None if args.distance is None else check_distance(args.distance)
    choice = InputChoice(dataset=args.source, left=args.left, right=args.right, camera=args.camera,
                         side_by_side=args.side_by_side, video_pair=tuple(args.video_pair) if args.video_pair else None,
                         side_by_side_video=args.side_by_side_video, rig=args.rig, rectified=args.rectified)
    choice.check()
    if args.view_save and not args.view:
        raise UserError("--view-save needs --view rerun")
    if args.max_frames is not None and args.max_frames < 1:
        raise UserError(f"--max-frames must be at least 1, got {args.max_frames}")
    view = None
    if args.view == "rerun":
        from stereohead.live.view import import_rerun

        import_rerun()  # the missing extra is one line, before any camera is opened
    if choice.live:
        rig, calibration = choice.live_rig()
    else:
        source, rig = choice.open_files()
    model_dir = None if args.method == "cog" else resolve_model_dir(args.model)
    # a rig file's path travels on, so that advice on training data can name it
    rig_source = rig
    if args.rig is not None and Path(args.rig).is_file() and as_rig(args.rig) == rig:
        rig_source = args.rig
    if choice.live:
        if model_dir is not None:
            _validation_gate(model_dir, rig, args.unvalidated)
        source = choice.open_live(rig, calibration)
    try:
        fps = args.fps or getattr(source, "fps", None) or 25.0
        filter_ = FilterSettings(fps=fps) if args.filter == "kalman" else False
        if TRACK_CHOICES[args.track] and not FrontEnd.can_track(args.detector):
            raise UserError(f"--track on follows the head with the disparity detector, not {args.detector!r}")
        est = Estimator.load(model_dir, rig_source, method=args.method, filter=filter_, backend=args.backend,
                             distance=band, track=TRACK_CHOICES[args.track], detector=args.detector,
                             align_rows=not args.no_align_rows,
                             report=lambda message: print(f"stereohead estimate: warning: {message}", file=sys.stderr))
        if args.view == "rerun":
            from stereohead.live.view import RerunView

            view = RerunView(rig, save=args.view_save, max_disparity=est.frontend.stereo.num_disparities)
    except BaseException:
        source.close()
        raise
    stats = run_estimator(est, source, args.out, video=args.video, fps=fps, progress=not args.quiet, view=view,
                          max_frames=args.max_frames)
    where = "standard output" if args.out == "-" else args.out
    done = f"{stats['frames']} frame(s) in {where}"
    if args.video:
        done += f" and {args.video}"
    if args.camera is not None:
        done += f" ({stats['dropped']} dropped while busy)"
    if stats["error"]:
        raise UserError(f"{stats['error']}; {done} (those before it)")
    if stats["interrupted"]:
        print(f"interrupted: {done}", file=sys.stderr)
        return 130
    rate = stats["frames"] / max(stats["seconds"], 1e-9)
    print(f"{done}; head found in {stats['found']} ({stats['found'] / max(stats['frames'], 1):.1%}); "
          f"{rate:.1f} frames/s ({est.method}, {est.backend})", file=sys.stderr)
    return 0


def _validation_gate(model_dir, rig, unvalidated: bool) -> None:
    """Camera and video runs: refuse a model without a passing validation record, warn on another rig."""
    from stereohead.model.validation import NotValidatedError, check_validated, rig_differences

    try:
        record = check_validated(model_dir)
    except NotValidatedError:
        if not unvalidated:
            raise
        print(f"stereohead estimate: warning: {model_dir} has no passing validation record; running it "
              "anyway (--unvalidated)", file=sys.stderr)
        return
    for line in rig_differences(record, rig):
        print(f"stereohead estimate: warning: the model was validated for another camera: {line}", file=sys.stderr)


def _add_validate(sub) -> None:
    from stereohead.runtime.estimator import BACKENDS, METHODS

    p = sub.add_parser("validate", help="validate a model on the full estimator (the gate before a real camera)",
                       description="Run the full estimator over rendered datasets of unseen people, score it "
                                   "against their ground truth, and on a pass write MODEL/validation.json. "
                                   "Exit 0: passed, 1: failed, 2: bad input.")
    p.add_argument("model_dir", nargs="?", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--data", nargs="+", default=None,
                   help="rendered datasets (default: the default suite, rendered once into --suite-dir)")
    p.add_argument("--suite", type=int, default=None, metavar="VERSION",
                   help="without --data: the default suite's version (default: the newest, each random-pose "
                        "set gated by its own thresholds, written in the suite's thresholds file; 3: the first "
                        "shipped model's record, one gate by the threshold flags)")
    p.add_argument("--report", default=None, help="report folder (default MODEL/validation-report)")
    p.add_argument("--suite-dir", default=None, help="where the default suite is cached (default: in stereohead's "
                                                    f"cache folder, ${CACHE_ENV}, else ~/.cache/stereohead)")
    p.add_argument("--thresholds", default=None,
                   help="TOML file with a [thresholds] table; for a suite with per-set thresholds, a file of "
                        "that suite's form (a table per set) read instead of its own")
    # the flags set a gate over all frames: for --data and suite 3 (suite 4's limits are its file's)
    p.add_argument("--max-pan-mae", type=float, default=None, help="largest pan MAE to pass, deg (default 12)")
    p.add_argument("--max-tilt-mae", type=float, default=None, help="largest tilt MAE to pass, deg (default 8)")
    p.add_argument("--min-detection", type=float, default=None, help="smallest detection rate to pass (default 0.9)")
    p.add_argument("--max-false-detection", type=float, default=None,
                   help="largest share of frames answered from a box that is not the head (default 1: no limit)")
    p.add_argument("--method", choices=METHODS, default="network")
    p.add_argument("--backend", choices=BACKENDS, default="auto")
    p.add_argument("--no-record", action="store_true", help="do not write MODEL/validation.json on a pass")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_validate)


def _validation_inputs(args):
    """The datasets, the gate and the suite version (None: the user's datasets) that ``args`` ask for."""
    from stereohead.eval.gate import Thresholds
    from stereohead.eval.suite import SUITE_VERSION, render_suite, suite_thresholds, thresholds_file

    given = {"max_pan_mae": args.max_pan_mae, "max_tilt_mae": args.max_tilt_mae, "min_detection": args.min_detection,
             "max_false_detection": args.max_false_detection}
    flags = [f"--{k.replace('_', '-')}" for k, v in given.items() if v is not None]
    if args.data and args.suite is not None:
        raise UserError("--suite picks the default suite; with --data DATASET ... drop it")
    version = None if args.data else (SUITE_VERSION if args.suite is None else args.suite)
    if version is not None and thresholds_file(version) is not None:
        if flags:
            raise UserError(f"suite v{version} gates each set by its own thresholds ({thresholds_file(version)}); "
                            f"{', '.join(flags)} apply to --data or --suite 3")
        gate = suite_thresholds(version, args.thresholds)
    else:
        gate = (Thresholds.from_toml(args.thresholds, **given) if args.thresholds
                else Thresholds(**{k: v for k, v in given.items() if v is not None}))
    data = args.data or render_suite(args.suite_dir, version=version, progress=not args.quiet)
    return data, gate, version


def _cmd_validate(args) -> int:
    from stereohead.eval.gate import Thresholds, set_failures, validate_model
    from stereohead.runtime.estimator import RECOMMENDED_MODEL, resolve_model_dir

    folder = resolve_model_dir(args.model_dir)
    data, gate, version = _validation_inputs(args)
    report = Path(args.report) if args.report else (Path("validation-report") if folder == RECOMMENDED_MODEL
                                                    else folder / "validation-report")
    result = validate_model(folder, data, report, gate, method=args.method, backend=args.backend,
                            write_record=not args.no_record, progress=not args.quiet, suite=version)
    m = result.metrics
    if not isinstance(gate, Thresholds):
        by_set, missed = m["groups"]["dataset"], set_failures(m, gate)
        for name in gate:
            s = by_set[name]
            print(f"{name}: pan / tilt MAE {s['pan_mae']:.2f} / {s['tilt_mae']:.2f} deg, head found in "
                  f"{s['detection_rate']:.1%}, false {s['false_detection_rate']:.1%} of {s['n_frames']} frames: "
                  + ("pass" if not missed[name] else "FAIL"))
    print(f"{folder}: pan / tilt / roll MAE {m['pan_mae']:.2f} / {m['tilt_mae']:.2f} / {m['roll_mae']:.2f} deg, "
          f"pan within 10 / 20 deg {m['drr10']:.1%} / {m['drr20']:.1%}, head found in {m['detection_rate']:.1%} "
          f"of {m['n_frames']} frames; {m['speed']['frames_per_s']:.1f} frames/s")
    print(f"report: {result.report_dir / 'report.md'}")
    if result.passed:
        print("PASSED" + (f"; recorded in {result.record_path}" if result.record_path else ""))
        return 0
    print("FAILED: " + "; ".join(result.failures))
    return 1


def add_commands(sub) -> None:
    """``estimate`` and ``validate`` on the subparsers ``sub``."""
    _add_estimate(sub)
    _add_validate(sub)
