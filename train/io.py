"""Model folders: ``model.safetensors`` + ``model.json`` (+ ``learning_curve.png``).

Layout
------
::

    MODEL_DIR/
      model.json           # format, version, inputs (kind, channels, 32x24, layout),
                           # outputs (angle ranges: the normalisation), network (sizes,
                           # per-angle or joint), inference (mirror_average, shift_average:
                           # whether predictions average each pattern with its mirror
                           # image and over moves of up to N pixels; absent = no),
                           # weights (file, SHA-256, tensor shapes),
                           # training (config, seed, data sources with manifest SHA-256,
                           # split, validation MAE/RMSE, history, epochs, seconds), versions
      model.safetensors    # w1 (n_inputs, groups*hidden), b1, w2 (groups, hidden, outputs), b2,
                           # input_mean, input_scale (n_inputs,): the input standardisation
                           # (a CNN: its features.* and head.* layers and the same two)
      learning_curve.png   # train loss and validation MAE per angle vs epoch

A folder is written complete into a temporary sibling and renamed into place, so
an interrupted save never leaves a half model, and an existing model is only
replaced when asked to.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from safetensors.torch import load_file, save_file

from stereohead import storage
from stereohead.patterns import PATTERN_HEIGHT, PATTERN_WIDTH, check_kind

from .config import MAX_SHIFT, check_shift
from .model import FORMAT, FORMAT_VERSION, PoseModel, network_from_metadata
from .plots import plot_learning_curve

__all__ = ["ModelFormatError", "save_model", "load_model", "check_model_dir", "METADATA_NAME", "WEIGHTS_NAME", "CURVE_NAME"]

METADATA_NAME = "model.json"
WEIGHTS_NAME = "model.safetensors"
CURVE_NAME = "learning_curve.png"


class ModelFormatError(ValueError):
    """A model folder is corrupt, incomplete or of an unknown format."""


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def check_model_dir(out: str | os.PathLike, overwrite: bool = False) -> None:
    """ValueError unless ``out`` is new, an empty folder, or (with ``overwrite``) a model folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise ValueError(f"{out} exists and is not empty; choose a new folder or pass --overwrite "
                             "(overwrite=True) to replace the model in it")
        if not (out / METADATA_NAME).is_file():
            raise ValueError(f"{out} is not empty and holds no {METADATA_NAME}: refusing to replace a folder "
                             "that is not a model folder")


def save_model(model: PoseModel, out_dir: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write ``model`` into the folder ``out_dir`` (created; atomically replaced).

    Parameters
    ----------
    model : PoseModel
    out_dir : path
        Must not exist, be empty, or (with ``overwrite``) hold a model.
    overwrite : bool
        Replace an existing model folder.

    Returns
    -------
    Path
        The model folder.
    """
    out = Path(out_dir)
    check_model_dir(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        tensors = {name: t.detach().contiguous() for name, t in model.net.state_dict().items()}
        save_file(tensors, tmp / WEIGHTS_NAME, metadata={"format": FORMAT})
        metadata = dict(model.metadata)
        metadata["weights"] = {"file": WEIGHTS_NAME, "sha256": storage.sha256_file(tmp / WEIGHTS_NAME),
                               "tensors": {k: list(v.shape) for k, v in tensors.items()}}
        (tmp / METADATA_NAME).write_text(json.dumps(metadata, indent=1, sort_keys=True) + "\n")
        training = metadata.get("training", {})
        if training.get("history"):
            config = training.get("config", {})
            loss = {"mse": "MSE", "l1": "mean absolute error"}.get(config.get("loss", "mse"), config.get("loss"))
            units = "degrees / mean range" if config.get("loss_units") == "degrees" else "normalised angles"
            plot_learning_curve(training["history"], tmp / CURVE_NAME, title=f"{model!r}",
                                loss_label=f"{loss}, {units}")
        for f in tmp.iterdir():
            _fsync(f)
        aside = None
        if out.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.replace(out, aside / out.name)
        os.replace(tmp, out)
        storage.fsync_dir(out.parent)
        if aside is not None:
            shutil.rmtree(aside)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    model.metadata = metadata
    return out


def _read_metadata(folder: Path) -> dict:
    if not folder.is_dir():
        raise FileNotFoundError(f"no model folder {folder}")
    path = folder / METADATA_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{folder} holds no {METADATA_NAME}: not a stereohead model folder")
    try:
        metadata = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFormatError(f"{path} is not valid JSON ({exc}): corrupt model folder") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise ModelFormatError(f"{path} is not a {FORMAT!r} file (format {metadata.get('format')!r})"
                               if isinstance(metadata, dict) else f"{path} is not a {FORMAT!r} file")
    if metadata.get("version") != FORMAT_VERSION:
        raise ModelFormatError(f"{path}: model format version {metadata.get('version')!r}, this stereohead "
                               f"reads version {FORMAT_VERSION}")
    missing = [k for k in ("inputs", "outputs", "network", "weights") if k not in metadata]
    if missing:
        raise ModelFormatError(f"{path} lacks the section(s) {', '.join(missing)}")
    return metadata


def load_model(model_dir: str | os.PathLike) -> PoseModel:
    """Read a model folder written by :func:`save_model`, checking it.

    Raises
    ------
    FileNotFoundError
        The folder, ``model.json`` or the weights file is missing.
    ModelFormatError
        Unknown format or version, a weights file that does not match its recorded
        SHA-256, tensors of the wrong shape, or a pattern spec this package does
        not produce.
    """
    folder = Path(model_dir)
    metadata = _read_metadata(folder)
    inputs = metadata["inputs"]
    try:
        channels = check_kind(inputs.get("kind") if isinstance(inputs, dict) else None)
    except ValueError as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: {exc}") from None
    spec = (list(channels), PATTERN_HEIGHT, PATTERN_WIDTH)
    if (inputs.get("channels"), inputs.get("height"), inputs.get("width")) != spec:
        raise ModelFormatError(f"{folder}: model made for {inputs.get('channels')} patterns of "
                               f"{inputs.get('height')}x{inputs.get('width')}; this package makes {spec[0]} "
                               f"patterns of {PATTERN_HEIGHT}x{PATTERN_WIDTH}")
    recorded = metadata["weights"]
    if not isinstance(recorded, dict) or not isinstance(recorded.get("file"), str) or "sha256" not in recorded:
        raise ModelFormatError(f"{folder / METADATA_NAME}: the weights section needs a file name and its sha256")
    weights = folder / recorded["file"]
    if not weights.is_file():
        raise FileNotFoundError(f"{folder}: weights file {weights.name} is missing")
    if storage.sha256_file(weights) != recorded["sha256"]:
        raise ModelFormatError(f"{weights} does not match the SHA-256 recorded in {METADATA_NAME}: "
                               "the file is corrupt or was replaced")
    inference = metadata.get("inference", {})
    try:
        if not isinstance(inference, dict) or not isinstance(inference.get("mirror_average", False), bool):
            raise ValueError("mirror_average must be true or false")
        check_shift(inference.get("shift_average", 0), "shift_average")
    except ValueError as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: the inference section must be an object with a "
                               f"true/false mirror_average and a shift_average of 0 to {MAX_SHIFT}, got "
                               f"{inference!r} ({exc})") from None
    try:
        net = network_from_metadata(metadata)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: bad network description ({exc})") from None
    tensors = load_file(weights)
    expected = {name: tuple(t.shape) for name, t in net.state_dict().items()}
    got = {name: tuple(t.shape) for name, t in tensors.items()}
    if got != expected:
        raise ModelFormatError(f"{weights}: tensors {got} do not match the network in {METADATA_NAME} "
                               f"(expected {expected})")
    net.load_state_dict(tensors)
    try:
        return PoseModel(net, metadata)
    except ValueError as exc:
        raise ModelFormatError(f"{folder}: {exc}") from None
