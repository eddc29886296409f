"""Writing model folders (layout: :mod:`stereohead.model.folder`; reading: :func:`stereohead.model.loading.load_model`).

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

from safetensors.torch import save_file

from stereohead.data import storage
from stereohead.errors import UserError
from stereohead.model.folder import CURVE_NAME, FORMAT, METADATA_NAME, WEIGHTS_NAME, ModelFormatError
from stereohead.model.loading import PoseModel, load_model
from stereohead.train.checkpoint import is_checkpoint_file
from stereohead.train.plots import plot_learning_curve

__all__ = ["ModelFormatError", "save_model", "load_model", "check_model_dir", "METADATA_NAME", "WEIGHTS_NAME",
           "CURVE_NAME"]


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def check_model_dir(out: str | os.PathLike, overwrite: bool = False) -> None:
    """UserError unless ``out`` is new, empty, a training in progress, or (with ``overwrite``) a model folder.

    A training in progress is a folder that holds only a training checkpoint
    (:data:`~stereohead.train.checkpoint.CHECKPOINT_NAME`, :mod:`stereohead.train.checkpoint`).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out} exists and is not a folder")
    if out.is_dir() and any(not is_checkpoint_file(f.name) for f in out.iterdir()):
        if not overwrite:
            raise UserError(f"{out} exists and is not empty; choose a new folder or pass --overwrite "
                             "(overwrite=True) to replace the model in it")
        if not (out / METADATA_NAME).is_file():
            raise UserError(f"{out} is not empty and holds no {METADATA_NAME}: refusing to replace a folder "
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
