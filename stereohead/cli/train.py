"""Training commands: ``train``, ``ensemble``, ``export``, ``evaluate``, ``train-detector``; shared flags."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from stereohead.errors import UserError


def _share_or_ids(text: str) -> float | tuple[int, ...]:
    """``0.2`` (share of the identities; ``0``: none) or ``3,17,42`` / ``7`` (identity ids)."""
    try:
        if text == "0" or ("." in text and "," not in text):
            return float(text)
        return tuple(int(v) for v in text.split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a share like 0.2 or identity ids like 3,17,42, "
                                         f"not {text!r}") from None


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
    "--network": ("network", str,
                  "mlp: the paper's three-layer perceptrons; cnn: a small CNN to compare (one joint net)"),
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

    from stereohead.model.folder import NETWORKS
    from stereohead.train.config import DEVICES, LOSS_UNITS, LOSSES, OPTIMIZERS, SCHEDULES, TrainConfig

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
    from stereohead.scenes.poses import PoseRanges
    from stereohead.train.config import TrainConfig

    ranges = {a: getattr(args, a) for a in ("pan", "tilt", "roll") if getattr(args, a) is not None}
    given = {"joint": args.joint, "mirror": args.mirror, "mirror_average": args.mirror_average,
             "ranges": PoseRanges(**ranges),
             **{name: getattr(args, name) for name, _k, _h in TRAIN_FLAGS.values()}}
    return TrainConfig(**{**given, **fields})


def _add_train(sub) -> None:
    from stereohead.frontend.pattern import KINDS
    from stereohead.train.config import TrainConfig

    p = sub.add_parser(
        "train", help="train the pan, tilt and roll networks on pattern datasets",
        description="Train three-layer pose networks (one per angle, or --joint) on the detected patterns of "
                    "one or more pattern datasets; writes weights, model.json and learning_curve.png.")
    default_inputs = TrainConfig.inputs
    p.add_argument("--inputs", choices=tuple(KINDS), default=default_inputs,
                   help=f"pattern channels the nets see (default {default_inputs})")
    p.add_argument("--data", nargs="+", required=True, metavar="PATTERNS", help="pattern dataset folder(s)")
    p.add_argument("--out", required=True, metavar="MODEL_DIR",
                   help="model folder (new or empty); a stopped training in it goes on where it stopped")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the model already in MODEL_DIR (or start a stopped training in it again)")
    add_train_config_flags(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args) -> int:
    from stereohead.train.checkpoint import CHECKPOINT_NAME
    from stereohead.train.core import resolve_device, train_pose_model
    from stereohead.train.data import load_pattern_sets
    from stereohead.train.io import check_model_dir, save_model

    config = train_config_from_args(args, inputs=args.inputs)
    resolve_device(config.device)  # a device that cannot be used is refused before any reading
    check_model_dir(args.out, args.overwrite)  # before the work, not after it
    arrays, sources = load_pattern_sets(args.data, args.inputs)
    for source in sources:
        print(f"{source['path']}: {source['n_used']} of {source['n']} patterns detected and used")
    checkpoint = Path(args.out) / CHECKPOINT_NAME
    if checkpoint.exists() and args.overwrite:
        checkpoint.unlink()
    elif checkpoint.exists():
        print(f"{args.out}: going on with the training stopped in it ({CHECKPOINT_NAME})")
    model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"], config,
                             sources=sources, progress=not args.quiet, checkpoint=checkpoint)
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
    p.add_argument("--out", default=None, metavar="FILE.onnx",
                   help="ONNX file (default MODEL_DIR/model.onnx; for the shipped model, recommended.onnx in the "
                        "working directory)")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:

    from stereohead.model.loading import load_model
    from stereohead.train.export import export_onnx

    model = load_model(args.model_dir)
    out = Path(args.out) if args.out else _beside_model(Path(args.model_dir), "model.onnx", "recommended.onnx")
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

    from stereohead.data.files import relative_names
    from stereohead.model.loading import load_model
    from stereohead.train.ensemble import ensemble_models
    from stereohead.train.io import check_model_dir, save_model

    check_model_dir(args.out, args.overwrite)
    sources = [str(Path(d).resolve()) for d in args.model_dirs]
    if len(set(sources)) != len(sources):
        raise UserError("a model folder is given twice; an ensemble of copies averages nothing")
    model = ensemble_models([load_model(d) for d in args.model_dirs], mirror_average=_mirror_average(args),
                            shift_average=args.shift_average, sources=relative_names(sources))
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
    p.add_argument("--out", default=None, metavar="DIR",
                   help="report folder (default MODEL_DIR/eval; for the shipped model, recommended-eval in the "
                        "working directory)")
    _add_inference_flags(p, "as the model was trained")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:

    from stereohead.eval.evaluate import evaluate_patterns, format_report, write_report
    from stereohead.model.loading import load_model

    model = load_model(args.model_dir)
    if args.mirror_average is not None or args.shift_average is not None:
        model = model.with_inference(_mirror_average(args), args.shift_average)
    print(model)
    result = evaluate_patterns(model, args.data)
    print(format_report(result["rows"]))
    print(f"head detected in {result['detected_share']:.1%} of the patterns")
    out = write_report(result, Path(args.out) if args.out else _beside_model(Path(args.model_dir), "eval",
                                                                              "recommended-eval"), args.model_dir)
    print(f"report: {out / 'report.json'}, {out / 'errors.png'}")
    return 0


def _add_ray_share(sub) -> None:
    p = sub.add_parser("ray-share", help="fit how much of the head's angle off the axis a model reports into pan "
                                         "and tilt",
                       description="Run the full estimator (defaults, no filter, the model's nets alone) over "
                                   "rendered datasets that spread heads across the image (robot scenes of people "
                                   "the model did not train on), fit pan_est = a pan + b azimuth + c and the same "
                                   "for tilt on elevation, and print the fits; with --out, write the model with "
                                   "the shares b recorded, which the estimator then takes off.")
    p.add_argument("model_dir", help="model folder")
    p.add_argument("--data", nargs="+", required=True, metavar="RENDERS", help="rendered dataset folder(s), "
                   "full frames")
    p.add_argument("--out", default=None, metavar="MODEL_DIR", help="write the model with the shares recorded here "
                   "(new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace the model already in --out")
    p.add_argument("--json", default=None, metavar="FILE", help="write the fits as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_ray_share)


def _cmd_ray_share(args) -> int:

    from stereohead.data.renders import open_dataset
    from stereohead.eval.ray_share import measure_ray_share
    from stereohead.model.loading import load_model
    from stereohead.train.io import check_model_dir, save_model

    if args.out is not None:
        check_model_dir(args.out, args.overwrite)
    model = load_model(args.model_dir)
    fit = measure_ray_share(model, [open_dataset(d) for d in args.data], progress=not args.quiet)
    for name, f, angle in (("pan", fit.pan, "azimuth"), ("tilt", fit.tilt, "elevation")):
        print(f"{name}_est = {f.a:.3f} {name} {f.b:+.3f} (+-{f.b_error:.3f}) {angle} {f.c:+.2f} over {f.n} heads "
              f"(rms {f.rms:.1f} deg; {angle} spread {f.spread:.1f} deg)")
    if args.json:
        Path(args.json).write_text(json.dumps(fit.to_dict(), indent=1) + "\n")
    if args.out is not None:
        out = save_model(model.with_inference(ray_share=fit.shares), args.out, overwrite=args.overwrite)
        print(f"{out}: ray share pan {fit.pan.b:+.3f}, tilt {fit.tilt.b:+.3f} recorded")
    return 0


def _beside_model(model_dir: Path, name: str, shipped_name: str) -> Path:
    """Where a command writes without ``--out``: ``MODEL_DIR/name``, never inside the installed package.

    The shipped model's folder is part of the installed package, so what is made from it goes to
    ``shipped_name`` in the working directory, as ``stereohead validate``'s report does.
    """
    from stereohead.runtime.estimator import RECOMMENDED_MODEL

    return Path(shipped_name) if model_dir.resolve() == RECOMMENDED_MODEL.resolve() else model_dir / name


def _identity_ids(text: str) -> tuple[int, ...]:
    """``56:64`` (a range, end excluded) or ``3,17,42`` (identity ids)."""
    try:
        if ":" in text:
            lo, hi = (int(v) for v in text.split(":"))
            return tuple(range(lo, hi))
        return tuple(int(v) for v in text.split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected identity ids like 56:64 or 3,17,42, not {text!r}") from None


def _add_train_detector(sub) -> None:
    p = sub.add_parser("train-detector", help="train the head net (the net detector) on rendered full frames",
                       description="Match every full frame of the rendered datasets as the estimator does, and "
                                   "train the head net (stereohead.frontend.detect.net) to find the rendered head "
                                   "in the disparity and gray image; writes model.json, model.safetensors and "
                                   "curve.png into --out.")
    p.add_argument("renders", nargs="+", metavar="RENDERS", help="rendered dataset folder(s) of full frames")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the net (use with --detector net)")
    p.add_argument("--val-identities", type=_identity_ids, default=(), metavar="IDS",
                   help="identities held out and scored each epoch: 56:64 or 3,17,42 (default: none)")
    p.add_argument("--epochs", type=int, default=None, help="passes over the frames (default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bands drawn, the order and the augmentation")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default 2)")
    p.set_defaults(func=_cmd_train_detector)


def _cmd_train_detector(args) -> int:
    from dataclasses import replace

    from stereohead.frontend.detect.net import save_head_net
    from stereohead.train.headnet import HeadNetConfig, head_examples, train_head_net
    from stereohead.train.plots import plot_head_net_curve

    for path in args.renders:
        if not (Path(path) / "manifest.json").is_file():
            raise UserError(f"{path} is not a rendered dataset (no manifest.json)")
    config = HeadNetConfig(seed=args.seed)
    if args.epochs is not None:
        if args.epochs < 1:
            raise UserError(f"--epochs must be at least 1, not {args.epochs}")
        config = replace(config, epochs=args.epochs)
    if args.threads is not None:
        config = replace(config, threads=args.threads)
    x, y, ids = head_examples(args.renders, seed=args.seed)  # bad input: UserError, one line
    net, curve = train_head_net(x, y, ids, args.val_identities, config)
    out = save_head_net(net, args.out, {**net.info, "renders": [str(Path(p).resolve()) for p in args.renders]})
    plot_head_net_curve(curve, out / "curve.png")
    print(f"{out}: head net on {net.info['training']['frames']} frames; curve: {out / 'curve.png'}")
    return 0


def add_commands(sub) -> None:
    """The model commands (train, export, ensemble, evaluate, ray-share, train-detector) on ``sub``."""
    _add_train(sub)
    _add_export(sub)
    _add_ensemble(sub)
    _add_evaluate(sub)
    _add_ray_share(sub)
    _add_train_detector(sub)
