"""The ``stereohead`` command line: a thin layer over the package's functions."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

RENDER_FLAGS = {
    # flag: (config field, help)
    "--seed": ("seed", "dataset seed: sample i depends only on (settings, seed, i)"),
    "--lighting": ("lighting", "comma-separated lighting presets, e.g. daylight,neon,side-lamp"),
    "--lux": ("lux", "illuminance at the face in lux; a comma-separated list is sampled uniformly (e.g. 230,110,35)"),
    "--scenario": ("scenario", "comma-separated scenarios: portrait, robot, studio"),
    "--resolution": ("resolution", "image size WIDTHxHEIGHT (320x240; 640x480)"),
    "--spp": ("spp", "samples per pixel"),
    "--max-depth": ("max_depth", "path length of the path tracer"),
    "--emitter-samples": ("emitter_samples", "light samples per camera sample (Mitsuba's direct integrator, "
                                             "max-depth 2): less render noise than more spp for the time"),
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
    "--rig": ("rig_file", "rig file (stereohead calibrate, rig convert): render through that camera's rectified "
                          "geometry (size, focal length, principal point, baseline, orientation) instead of "
                          "--resolution, --focal-length, --sensor-width, --baseline and --rig-orientation"),
    "--camera-height": ("camera_height", "camera height above the floor in metres (default: the scenario's)"),
    "--camera-tilt": ("camera_tilt", "camera tilt in degrees, > 0 looks down (default: the scenario's)"),
    "--head-detail": ("head_detail", "head model detail: full or test (small, fast)"),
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
    import importlib.util
    import json

    from .render.bench import bench_render, default_cases, format_table, parse_cases
    from .render.config import load_config

    overrides = {name: getattr(args, name) for flag, (name, _h) in RENDER_FLAGS.items() if flag not in _RUN_FLAGS}
    config = load_config(args.config, n=args.n, **overrides)
    cases = parse_cases(args.cases) if args.cases else default_cases(ray=importlib.util.find_spec("ray") is not None)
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
    "--match-border": ("match_border", _on_off, "also match the left band the search range leaves: on or off"),
    "--refine-window": ("refine_window", int, "window (odd, px) of the sub-pixel refinement in the head box, 0 = off"),
    "--refine-method": ("refine_method", str, "sub-pixel refinement: plane (iterated, the default) or step "
                                              "(one plain step, the earlier default)"),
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
    "--device": ("device", str, "where to train: cpu, cuda (an NVIDIA GPU; refused where torch sees none) or auto "
                                "(the GPU when there is one); the model is saved for the CPU either way"),
}


def add_train_config_flags(p: argparse.ArgumentParser, mirror_by_default: bool = False) -> None:
    """The training hyper-parameter flags of ``stereohead train`` (TrainConfig's defaults) on ``p``.

    Benchmarks that train take the same flags; read them back with :func:`train_config_from_args`.
    With ``mirror_by_default`` mirrored patterns are on unless ``--no-mirror`` is given.
    """
    from dataclasses import fields

    from .train.config import DEVICES, LOSS_UNITS, LOSSES, NETWORKS, OPTIMIZERS, SCHEDULES, TrainConfig

    defaults = {f.name: f.default for f in fields(TrainConfig)}
    choices = {"optimizer": OPTIMIZERS, "schedule": SCHEDULES, "network": NETWORKS, "loss": LOSSES,
               "loss_units": LOSS_UNITS, "device": DEVICES}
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
    from .train.core import resolve_device
    from .train.io import check_model_dir

    config = train_config_from_args(args, inputs=args.inputs)
    resolve_device(config.device)  # a device that cannot be used is refused before any reading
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


def _add_estimate(sub) -> None:
    from .estimator import BACKENDS, METHODS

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
    p.add_argument("--unvalidated", action="store_true",
                   help="run a camera/video source with a model that has no passing validation record")
    p.add_argument("--method", choices=METHODS, default="network",
                   help="network: the pose network; cog: the second paper's centre-of-gravity yaw (pan only)")
    p.add_argument("--filter", choices=("kalman", "none"), default="kalman", help="Kalman filter over time")
    p.add_argument("--backend", choices=BACKENDS, default="auto", help="how the network runs (auto: onnxruntime)")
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
    from .estimator import Estimator, as_rig, resolve_model_dir
    from .outputs import run_estimator
    from .sources import DatasetFrames, ImagePairFrames
    from .tracking import FilterSettings

    inputs = {"a dataset folder": args.source is not None, "--left/--right": bool(args.left or args.right),
              "--camera": args.camera is not None, "--video-pair": args.video_pair is not None,
              "--side-by-side-video": args.side_by_side_video is not None}
    chosen = [k for k, v in inputs.items() if v]
    if len(chosen) != 1:
        raise ValueError("give one input: a dataset folder, --left GLOB --right GLOB --rig RIG, --camera DEV[,DEV], "
                         "--video-pair L R or --side-by-side-video V" + (f" (got {' and '.join(chosen)})" if chosen else ""))
    if args.side_by_side and args.camera is None:
        raise ValueError("--side-by-side goes with --camera (for a file use --side-by-side-video)")
    if args.view_save and not args.view:
        raise ValueError("--view-save needs --view rerun")
    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames must be at least 1, got {args.max_frames}")
    view = None
    if args.view == "rerun":
        from .liveview import import_rerun

        import_rerun()  # the missing extra is one line, before any camera is opened
    live = args.camera is not None or args.video_pair is not None or args.side_by_side_video is not None
    if args.source is not None:
        source = DatasetFrames(args.source)
        rig = as_rig(args.rig) if args.rig else source.rig
    elif not live:
        if args.left is None or args.right is None or args.rig is None:
            raise ValueError("image pairs need all three of --left GLOB, --right GLOB and --rig RIG")
        rig = as_rig(args.rig)
        source = ImagePairFrames(args.left, args.right, rig)
    else:
        from .capture import live_rig

        rig, calibration = live_rig(args.rig, args.rectified)
    model_dir = None if args.method == "cog" else resolve_model_dir(args.model)
    if live and model_dir is not None:
        _validation_gate(model_dir, rig, args.unvalidated)
    if live:
        from .capture import camera_frames, parse_devices, side_by_side_video_frames, video_pair_frames

        if args.camera is not None:
            source = camera_frames(parse_devices(args.camera), rig, side_by_side=args.side_by_side,
                                   calibration=calibration)
        elif args.video_pair is not None:
            source = video_pair_frames(*args.video_pair, rig, calibration=calibration)
        else:
            source = side_by_side_video_frames(args.side_by_side_video, rig, calibration=calibration)
    try:
        fps = args.fps or getattr(source, "fps", None) or 25.0
        filter_ = FilterSettings(fps=fps) if args.filter == "kalman" else False
        est = Estimator.load(model_dir, rig, method=args.method, filter=filter_, backend=args.backend)
        if args.view == "rerun":
            from .liveview import RerunView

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
        raise ValueError(f"{stats['error']}; {done} (those before it)")
    if stats["interrupted"]:
        print(f"interrupted: {done}", file=sys.stderr)
        return 130
    rate = stats["frames"] / max(stats["seconds"], 1e-9)
    print(f"{done}; head found in {stats['found']} ({stats['found'] / max(stats['frames'], 1):.1%}); "
          f"{rate:.1f} frames/s ({est.method}, {est.backend})", file=sys.stderr)
    return 0


def _validation_gate(model_dir, rig, unvalidated: bool) -> None:
    """Camera and video runs: refuse a model without a passing validation record, warn on another rig."""
    from .validation import NotValidatedError, check_validated, rig_differences

    try:
        record = check_validated(model_dir)
    except NotValidatedError as exc:
        if not unvalidated:
            raise
        print(f"stereohead estimate: warning: {model_dir} has no passing validation record; running it "
              "anyway (--unvalidated)", file=sys.stderr)
        return
    for line in rig_differences(record, rig):
        print(f"stereohead estimate: warning: the model was validated for another camera: {line}", file=sys.stderr)


def _add_validate(sub) -> None:
    from .estimator import BACKENDS, METHODS

    p = sub.add_parser("validate", help="validate a model on the full estimator (the gate before a real camera)",
                       description="Run the full estimator over rendered datasets of unseen people, score it "
                                   "against their ground truth, and on a pass write MODEL/validation.json. "
                                   "Exit 0: passed, 1: failed, 2: bad input.")
    p.add_argument("model_dir", nargs="?", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--data", nargs="+", default=None,
                   help="rendered datasets (default: the default suite, rendered once into --suite-dir)")
    p.add_argument("--report", default=None, help="report folder (default MODEL/validation-report)")
    p.add_argument("--suite-dir", default=None, help="where the default suite is cached "
                                                    "(default $STEREOHEAD_CACHE or ~/.cache/stereohead)")
    p.add_argument("--thresholds", default=None, help="TOML file with a [thresholds] table")
    p.add_argument("--max-pan-mae", type=float, default=None, help="largest pan MAE to pass, deg (default 12)")
    p.add_argument("--max-tilt-mae", type=float, default=None, help="largest tilt MAE to pass, deg (default 8)")
    p.add_argument("--min-detection", type=float, default=None, help="smallest detection rate to pass (default 0.9)")
    p.add_argument("--method", choices=METHODS, default="network")
    p.add_argument("--backend", choices=BACKENDS, default="auto")
    p.add_argument("--no-record", action="store_true", help="do not write MODEL/validation.json on a pass")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_validate)


def _cmd_validate(args) -> int:
    from .estimator import RECOMMENDED_MODEL, resolve_model_dir
    from .eval.gate import Thresholds, validate_model
    from .eval.suite import render_suite

    folder = resolve_model_dir(args.model_dir)
    given = {"max_pan_mae": args.max_pan_mae, "max_tilt_mae": args.max_tilt_mae, "min_detection": args.min_detection}
    thresholds = (Thresholds.from_toml(args.thresholds, **given) if args.thresholds
                  else Thresholds(**{k: v for k, v in given.items() if v is not None}))
    data = args.data or render_suite(args.suite_dir, progress=not args.quiet)
    report = Path(args.report) if args.report else (Path("validation-report") if folder == RECOMMENDED_MODEL
                                                    else folder / "validation-report")
    result = validate_model(folder, data, report, thresholds, method=args.method, backend=args.backend,
                            write_record=not args.no_record, progress=not args.quiet)
    m = result.metrics
    print(f"{folder}: pan / tilt / roll MAE {m['pan_mae']:.2f} / {m['tilt_mae']:.2f} / {m['roll_mae']:.2f} deg, "
          f"pan within 10 / 20 deg {m['drr10']:.1%} / {m['drr20']:.1%}, head found in {m['detection_rate']:.1%} "
          f"of {m['n_frames']} frames; {m['speed']['frames_per_s']:.1f} frames/s")
    print(f"report: {result.report_dir / 'report.md'}")
    if result.passed:
        print("PASSED" + (f"; recorded in {result.record_path}" if result.record_path else ""))
        return 0
    print("FAILED: " + "; ".join(result.failures))
    return 1


def _board_size(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS such as 9x6, not {text!r}") from None
    return cols, rows


def _add_camera(sub) -> None:
    """``calibrate``, ``rectify`` and ``rig convert``: from a real stereo camera to a rig file."""
    p = sub.add_parser(
        "calibrate", help="calibrate a stereo camera from image pairs of a chessboard or ChArUco board",
        description="Find the board in every image pair, calibrate both cameras (intrinsics with distortion) "
                    "and their extrinsics, rectify, and write a rig file for render --rig, rectify and the estimator.")
    p.add_argument("--left", required=True, metavar="GLOB", help="first (left, or upper) camera's images, e.g. 'cal/left*.jpg'")
    p.add_argument("--right", required=True, metavar="GLOB", help="second (right, or lower) camera's images")
    p.add_argument("--board", type=_board_size, default=(9, 6), metavar="COLSxROWS",
                   help="chessboard inner corners (default 9x6); with --charuco the board's squares")
    p.add_argument("--square", type=float, required=True, metavar="METRES", help="edge of one square in metres")
    p.add_argument("--charuco", action="store_true", help="the board is a ChArUco board (cv2.aruco)")
    p.add_argument("--marker", type=float, default=None, metavar="METRES",
                   help="ChArUco marker edge in metres (default 0.75 * square)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="ChArUco marker dictionary (default DICT_5X5_100)")
    p.add_argument("--out", required=True, metavar="RIG.json", help="rig file to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing rig file")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="write DIR/calibration.json (errors, views used and rejected) and DIR/rectified_pairs.png")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="rectification scaling: 0 only valid pixels (default), 1 all source pixels")
    p.add_argument("--max-edge-width", type=float, default=5.0, metavar="PX",
                   help="reject views whose board edges are wider than this (blur), pixels (default 5)")
    p.add_argument("--min-views", type=int, default=5, help="fewest usable pairs (default 5)")
    p.add_argument("--distortion", choices=("plumb_bob", "radtan", "rational"), default="plumb_bob",
                   help="lens model: plumb_bob k1 k2 p1 p2 k3 (default), radtan k1 k2 p1 p2 (Kalibr's), "
                        "rational k1..k6 p1 p2 (wide-angle lenses)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("rectify", help="rectify raw image pairs with a rig file's calibration",
                       description="Undistort and rectify image pairs; writes DIR/left/*.png, DIR/right/*.png and "
                                   "DIR/rig.json (the rectified rig, for images taken as they are).")
    p.add_argument("--rig", required=True, metavar="RIG.json", help="rig file with a calibration")
    p.add_argument("--left", required=True, metavar="GLOB", help="first camera's raw images")
    p.add_argument("--right", required=True, metavar="GLOB", help="second camera's raw images")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_rectify)

    p = sub.add_parser("rig", help="rig files: convert from and to other calibration formats")
    rig_sub = p.add_subparsers(dest="rig_command", required=True)
    from .rigformats import FORMATS

    c = rig_sub.add_parser(
        "convert", help="convert a calibration between formats",
        description="Read and write stereohead rig files, OpenCV stereo YAML (M1 D1 M2 D2 R T), a pair of ROS "
                    "camera_info YAML files (LEFT.yaml,RIGHT.yaml), Kalibr camchain.yaml and ZED SN<serial>.conf. "
                    "Formats are detected from the content and extension unless given.")
    c.add_argument("input", metavar="IN", help="calibration file (ROS: LEFT.yaml,RIGHT.yaml)")
    c.add_argument("output", metavar="OUT", help="file to write (ROS: LEFT.yaml,RIGHT.yaml)")
    c.add_argument("--from", dest="from_format", choices=FORMATS, default=None, help="input format")
    c.add_argument("--to", dest="to_format", choices=FORMATS, default=None, help="output format")
    c.add_argument("--resolution", default=None, metavar="WxH",
                   help="image size: which of a ZED file's resolutions (default HD, 1280x720); the size of OpenCV "
                        "stereo files, which hold none")
    c.add_argument("--alpha", type=float, default=0.0, help="rectification scaling of a raw calibration (default 0)")
    c.add_argument("--overwrite", action="store_true", help="replace existing output files")
    c.set_defaults(func=_cmd_rig_convert)


def _cmd_calibrate(args) -> int:
    from pathlib import Path

    from .calibrate import DISTORTION_MODELS, Board, calibrate_stereo, write_report
    from .rigfile import save_rig

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise ValueError(f"{out} exists; pass --overwrite to replace it")
    board = Board(args.board[0], args.board[1], args.square, "charuco" if args.charuco else "chessboard",
                  args.marker, args.dictionary)
    result = calibrate_stereo(args.left, args.right, board, alpha=args.alpha, max_edge_width=args.max_edge_width,
                              min_views=args.min_views, mono_flags=DISTORTION_MODELS[args.distortion],
                              progress=not args.quiet)
    rep = result.report
    for r in rep["views_rejected"]:
        print(f"rejected {r['left']} / {r['right']}: {r['reason']} ({r.get('detail', '')})")
    rig = result.calibration.rectified_rig()
    save_rig(out, rig, result.calibration)
    row = rep["rectified_row_error_px"]
    print(f"{out}: {len(rep['views_used'])} pairs used, {len(rep['views_rejected'])} rejected; stereo RMS "
          f"{rep['stereo_rms_px']:.3f} px (cameras alone {rep['mono_rms_px']['left']:.3f}, "
          f"{rep['mono_rms_px']['right']:.3f}); rectified {row['axis']} error mean {row['mean']:.3f} px, "
          f"max {row['max']:.3f} px")
    print(f"rectified rig: {rig.width}x{rig.height}, fx {rig.fx:.2f} fy {rig.fy:.2f} cx {rig.cx:.2f} cy {rig.cy:.2f}, "
          f"{rig.orientation} baseline {rig.baseline:.4f} m")
    if args.report:
        print(f"report: {write_report(result, args.report) / 'calibration.json'}")
    return 0


def _cmd_rectify(args) -> int:
    from .rectify import rectify_folder

    stats = rectify_folder(args.rig, args.left, args.right, args.out, progress=not args.quiet)
    for r in stats["unpaired"]:
        print(f"skipped {r['left'] or r['right']}: {r['detail']}")
    print(f"{args.out}: {stats['written']} rectified pairs, rig {stats['rig']}")
    return 0


def _cmd_rig_convert(args) -> int:
    from .rigformats import convert

    info = convert(args.input, args.output, args.from_format, args.to_format, resolution=args.resolution,
                   alpha=args.alpha, overwrite=args.overwrite)
    print(f"{args.input} ({info['from']}) -> {args.output} ({info['to']}); rectified rig: {info['rig']}")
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
    _add_estimate(sub)
    _add_validate(sub)
    _add_camera(sub)
    _add_bench(sub)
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
