"""The ``stereohead`` command line: a thin layer over the package's functions."""

from __future__ import annotations

import argparse
import os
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


def _int_or_off(text: str) -> int | None:
    return None if text.lower() in ("off", "none") else int(text)


def _on_off(text: str) -> bool:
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
    "--stereo-colour": ("use_colour", _on_off, "match RGB instead of gray (SGBM): on or off"),
    "--fill-invalid": ("fill_invalid", _on_off, "fill invalid disparities along scanlines: on or off"),
    "--texture-sigma": ("texture_sigma", float, "gray-level std at which the texture confidence is 0.5"),
}


def _add_patterns(sub) -> None:
    p = sub.add_parser(
        "patterns", help="build the pose networks' pattern dataset from a rendered dataset",
        description="Run the estimator's stereo on every rendered pair, crop the head (ground-truth box or "
                    "detector) and store 32x24 depth+gray patterns with the labels; resumable.")
    p.add_argument("dataset", help="rendered dataset folder")
    p.add_argument("--out", default=None,
                   help="pattern dataset folder (default: DATASET-patterns-truth for --crop truth, "
                        "DATASET-patterns-DETECTOR for --crop detector, next to DATASET)")
    p.add_argument("--crop", choices=("truth", "detector"), default="truth",
                   help="head box from the rendered mask (truth) or from the head detector (default truth)")
    p.add_argument("--detector", default="disparity",
                   help="detection method for --crop detector: disparity or skin (default disparity)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: the number of CPU cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    metavars = {int: "N", float: "X", str: "NAME", _int_or_off: "N|off", _on_off: "on|off"}
    for flag, (name, kind, help_text) in STEREO_FLAGS.items():
        p.add_argument(flag, dest=f"stereo_{name}", type=kind, default=argparse.SUPPRESS, metavar=metavars[kind],
                       help=help_text)
    p.set_defaults(func=_cmd_patterns)


def _cmd_patterns(args) -> int:
    from .detect import DETECTORS
    from .patterns import build_patterns

    if args.detector not in DETECTORS:
        raise ValueError(f"unknown detector {args.detector!r}; choose one of {', '.join(DETECTORS)}")

    given = {name: getattr(args, f"stereo_{name}") for name, _k, _h in STEREO_FLAGS.values()
             if hasattr(args, f"stereo_{name}")}
    out = args.out or f"{args.dataset.rstrip('/')}-patterns-{'truth' if args.crop == 'truth' else args.detector}"
    stats = build_patterns(args.dataset, out, crop=args.crop, stereo=given,
                           detector=args.detector, workers=args.workers, progress=not args.quiet)
    print(f"{out}: {stats['patterns']} patterns ({stats['skipped']} already there, {stats['written']} built "
          f"in {stats['seconds']:.1f} s); detected {stats['detected']} ({stats['detected_share']:.1%})")
    if stats["written"]:
        print(f"throughput {stats['pairs_per_second']:.1f} pairs/s")
    if stats["preview"]:
        print(f"preview: {stats['preview']}")
    return 0


def _share_or_ids(text: str) -> float | tuple[int, ...]:
    """``0.2`` (share of the identities; ``0``: none) or ``3,17,42`` / ``7`` (identity ids)."""
    try:
        if text == "0" or ("." in text and "," not in text):
            return float(text)
        return tuple(int(v) for v in text.split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a share like 0.2 or identity ids like 3,17,42, not {text!r}") from None


def _widths(text: str) -> tuple[int, ...]:
    try:
        widths = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three channel counts like 32,64,128, not {text!r}") from None
    return widths


def _angle_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a range LO:HI in degrees, not {text!r}") from None
    return lo, hi


TRAIN_FLAGS = {
    # flag: (TrainConfig field, type, help); the defaults shown are TrainConfig's
    "--network": ("network", str, "mlp: the paper's three-layer perceptrons; cnn: a small CNN to compare (one joint net)"),
    "--hidden": ("hidden", int, "hidden units per net (cnn: its fully connected layer)"),
    "--conv-widths": ("conv_widths", _widths, "channels of the CNN's three convolution blocks"),
    "--epochs": ("epochs", int, "training epochs (the most, with --early-stopping)"),
    "--batch-size": ("batch_size", int, "patterns per gradient step"),
    "--optimizer": ("optimizer", str, "sgd: back-propagation with momentum; adam"),
    "--lr": ("lr", float, "learning rate"),
    "--loss": ("loss", str, "mse: squared error of the normalised angles (back-propagation's); "
                            "l1: their absolute error, the measure the MAE reports"),
    "--loss-units": ("loss_units", str, "each angle's error in the loss as its normalised angle, or in degrees "
                                        "(over the mean range): every degree of pan, tilt and roll alike"),
    "--momentum": ("momentum", float, "SGD momentum"),
    "--weight-decay": ("weight_decay", float, "L2 weight decay"),
    "--schedule": ("schedule", str, "learning rate per epoch: constant, cosine decay, or x0.1 every epochs/3"),
    "--early-stopping": ("early_stopping", int,
                         "patience in epochs: each net keeps its best validation epoch; stop when none improves"),
    "--val-identities": ("val_identities", _share_or_ids,
                         "validation identities, held out whole: a share like 0.2 (0: none) or ids like 3,17,42"),
    "--shift": ("shift", int, "augmentation: move training patterns by up to N pattern pixels per axis (0: off)"),
    "--shift-average": ("shift_average", int, "the model predicts the mean over each pattern moved by up to N "
                                              "pattern pixels per axis: (2N+1)^2 forward passes (0: off)"),
    "--seed": ("seed", int, "seed of the weights, split and batch order: same seed, same weights"),
    "--threads": ("threads", int, "torch threads (results are reproducible for a fixed count)"),
}


def add_train_config_flags(p: argparse.ArgumentParser, mirror_by_default: bool = False) -> None:
    """The training hyper-parameter flags of ``stereohead train`` (TrainConfig's defaults) on ``p``.

    Benchmarks that train take the same flags; read them back with :func:`train_config_from_args`.
    With ``mirror_by_default`` mirrored patterns are on unless ``--no-mirror`` is given.
    """
    from dataclasses import fields

    from .train.config import LOSS_UNITS, LOSSES, NETWORKS, OPTIMIZERS, SCHEDULES, TrainConfig

    defaults = {f.name: f.default for f in fields(TrainConfig)}
    choices = {"optimizer": OPTIMIZERS, "schedule": SCHEDULES, "network": NETWORKS, "loss": LOSSES,
               "loss_units": LOSS_UNITS}
    metavars = {int: "N", float: "X", _share_or_ids: "SHARE|IDS", _widths: "A,B,C"}
    p.add_argument("--joint", action="store_true", help="one net with three outputs instead of one per angle")
    if mirror_by_default:
        p.add_argument("--no-mirror", dest="mirror", action="store_false", help="do not add mirrored patterns")
    else:
        p.add_argument("--mirror", action="store_true",
                       help="also train on left-right mirrored patterns (pan and roll negated)")
    p.add_argument("--mirror-average", action="store_true",
                   help="the model predicts the mean of each pattern's angles and its mirror image's "
                        "(pan and roll negated): exactly symmetric, twice the inference cost")
    for flag, (name, kind, help_text) in TRAIN_FLAGS.items():
        shown = defaults[name]
        shown = "off" if shown is None else ",".join(map(str, shown)) if isinstance(shown, tuple) else shown
        p.add_argument(flag, dest=name, type=kind, default=defaults[name], choices=choices.get(name),
                       metavar=None if name in choices else metavars[kind], help=f"{help_text} (default {shown})")
    for angle in ("pan", "tilt", "roll"):
        lo, hi = getattr(TrainConfig().ranges, angle)
        p.add_argument(f"--{angle}", type=_angle_range, default=None, metavar="LO:HI",
                       help=f"{angle} range in degrees mapped to the output unit (default {lo:g}:{hi:g})")


def train_config_from_args(args: argparse.Namespace, **fields):
    """The TrainConfig that :func:`add_train_config_flags`' flags in ``args`` describe; ``fields`` override."""
    from .scenes import PoseRanges
    from .train import TrainConfig

    ranges = {a: getattr(args, a) for a in ("pan", "tilt", "roll") if getattr(args, a) is not None}
    given = {"joint": args.joint, "mirror": args.mirror, "mirror_average": args.mirror_average,
             "ranges": PoseRanges(**ranges),
             **{name: getattr(args, name) for name, _k, _h in TRAIN_FLAGS.values()}}
    return TrainConfig(**{**given, **fields})


def _add_train(sub) -> None:
    from .patterns import KINDS
    from .train.config import TrainConfig

    p = sub.add_parser(
        "train", help="train the pan, tilt and roll networks on pattern datasets",
        description="Train three-layer pose networks (one per angle, or --joint) on the detected patterns of "
                    "one or more pattern datasets; writes weights, model.json and learning_curve.png.")
    default_inputs = TrainConfig.inputs
    p.add_argument("--inputs", choices=tuple(KINDS), default=default_inputs,
                   help=f"pattern channels the nets see (default {default_inputs})")
    p.add_argument("--data", nargs="+", required=True, metavar="PATTERNS", help="pattern dataset folder(s)")
    p.add_argument("--out", required=True, metavar="MODEL_DIR", help="model folder (new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace the model already in MODEL_DIR")
    add_train_config_flags(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args) -> int:
    from .train import load_pattern_sets, save_model, train_pose_model
    from .train.io import check_model_dir

    config = train_config_from_args(args, inputs=args.inputs)
    check_model_dir(args.out, args.overwrite)  # before the work, not after it
    arrays, sources = load_pattern_sets(args.data, args.inputs)
    for source in sources:
        print(f"{source['path']}: {source['n_used']} of {source['n']} patterns detected and used")
    model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"], config,
                             sources=sources, progress=not args.quiet)
    out = save_model(model, args.out, overwrite=args.overwrite)
    info = model.metadata["training"]
    print(f"{out}: {model!r}; {info['n_train']} training patterns ({len(info['train_identities'])} identities), "
          f"{info['epochs_run']} epochs in {info['seconds']:.1f} s")
    if info["validation"]:
        v = info["validation"]
        ids = v["identities"]
        shown = ", ".join(map(str, ids[:10])) + (f", ... ({len(ids)} in all; see model.json)" if len(ids) > 10 else "")
        print(f"validation ({v['n']} patterns of identities {shown}): MAE "
              + ", ".join(f"{a} {v['mae'][a]:.2f}" for a in ("pan", "tilt", "roll")) + " deg")
    return 0


def _add_export(sub) -> None:
    p = sub.add_parser("export", help="export a trained model as one ONNX graph",
                       description="Write the model's networks as one ONNX graph, (N, C, 32, 24) float32 patterns "
                                   "-> (N, 3) pan, tilt, roll degrees, checked against PyTorch with onnxruntime.")
    p.add_argument("model_dir", help="model folder written by stereohead train")
    p.add_argument("--out", default=None, metavar="FILE.onnx", help="ONNX file (default MODEL_DIR/model.onnx)")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:
    from pathlib import Path

    from .train import export_onnx, load_model

    model = load_model(args.model_dir)
    out = Path(args.out) if args.out else Path(args.model_dir) / "model.onnx"
    try:
        result = export_onnx(model, out)
    except ModuleNotFoundError as exc:
        print(f"stereohead export: error: {exc}; pip install onnx onnxruntime", file=sys.stderr)
        return 2
    print(f"{out}: {model!r}; onnxruntime vs PyTorch max difference {result['max_abs_diff_deg']:.2e} deg "
          f"(tolerance {result['tolerance_deg']:g})")
    return 0


def _add_inference_flags(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--mirror-average", choices=("on", "off"), default=None,
                   help=f"average each pattern with its mirror image, or not (default: {default})")
    p.add_argument("--shift-average", type=int, default=None, metavar="N",
                   help=f"average over the pattern moved by up to N pattern pixels (default: {default})")


def _mirror_average(args) -> bool | None:
    return None if args.mirror_average is None else args.mirror_average == "on"


def _add_ensemble(sub) -> None:
    p = sub.add_parser("ensemble", help="combine trained models into one that averages their angles",
                       description="Write one model folder whose prediction is the mean of the given models' "
                                   "(trained for the same input kind and angle ranges, e.g. with other seeds).")
    p.add_argument("model_dirs", nargs="+", metavar="MODEL_DIR", help="two or more model folders")
    p.add_argument("--out", required=True, metavar="MODEL_DIR", help="ensemble model folder (new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace the model already in --out")
    _add_inference_flags(p, "the members', which must agree")
    p.set_defaults(func=_cmd_ensemble)


def _cmd_ensemble(args) -> int:
    from pathlib import Path

    from .train import ensemble_models, load_model, save_model
    from .train.io import check_model_dir

    check_model_dir(args.out, args.overwrite)
    sources = [str(Path(d).resolve()) for d in args.model_dirs]
    if len(set(sources)) != len(sources):
        raise ValueError("a model folder is given twice; an ensemble of copies averages nothing")
    model = ensemble_models([load_model(d) for d in args.model_dirs], mirror_average=_mirror_average(args),
                            shift_average=args.shift_average, sources=sources)
    out = save_model(model, args.out, overwrite=args.overwrite)
    print(f"{out}: {model!r}")
    return 0


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="score a trained model on held-out pattern datasets",
                       description="Predict the poses of the detected patterns of held-out pattern datasets "
                                   "(e.g. unseen identities) and report the errors per angle, lighting, lux and "
                                   "scenario; writes report.json and errors.png.")
    p.add_argument("model_dir", help="model folder written by stereohead train")
    p.add_argument("--data", nargs="+", required=True, metavar="PATTERNS", help="pattern dataset folder(s)")
    p.add_argument("--out", default=None, metavar="DIR", help="report folder (default MODEL_DIR/eval)")
    _add_inference_flags(p, "as the model was trained")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:
    from pathlib import Path

    from .eval import evaluate_patterns, format_report
    from .eval.validate import write_report
    from .train import load_model

    model = load_model(args.model_dir)
    if args.mirror_average is not None or args.shift_average is not None:
        model = model.with_inference(_mirror_average(args), args.shift_average)
    print(model)
    result = evaluate_patterns(model, args.data)
    print(format_report(result["rows"]))
    print(f"head detected in {result['detected_share']:.1%} of the patterns")
    out = write_report(result, args.out or Path(args.model_dir) / "eval", args.model_dir)
    print(f"report: {out / 'report.json'}, {out / 'errors.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stereohead", description="Synthetic stereo head-pose data and estimation.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_render(sub)
    _add_preview(sub)
    _add_patterns(sub)
    _add_train(sub)
    _add_export(sub)
    _add_ensemble(sub)
    _add_evaluate(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .render.mitsuba_env import MitsubaUnavailableError
    from .storage import DatasetError

    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, NotADirectoryError, DatasetError, MitsubaUnavailableError) as exc:
        print(f"stereohead {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
