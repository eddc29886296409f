"""The pose-model folder format, without torch: names, versions and ``model.json`` checks.

A model folder (written by :func:`stereohead.train.io.save_model`, read by
:func:`stereohead.model.loading.load_model`)::

    MODEL_DIR/
      model.json           # format, version, inputs (kind, channels, 32x24, layout),
                           # outputs (angle ranges: the normalisation), network (sizes,
                           # per-angle or joint), inference (mirror_average, shift_average,
                           # ray_share where fitted, and where validated beyond the
                           # training band, distance),
                           # weights (file, SHA-256, tensor shapes), training (config, seed,
                           # data sources with manifest SHA-256, identities, split, validation
                           # figures, history), versions
      model.safetensors    # the weights, with the input standardisation
      learning_curve.png   # train loss and validation MAE per angle vs epoch
      validation.json      # written by ``stereohead validate`` when the model passes

This module is what the command line and the robot-side checks read without
loading the networks (no torch import).
"""

from __future__ import annotations

import json
from pathlib import Path

from stereohead.errors import InputNotFoundError, UserError

__all__ = ["FORMAT", "FORMAT_VERSION", "NETWORKS", "CNN_WIDTHS", "MAX_SHIFT", "check_shift", "MAX_RAY_SHARE",
           "check_ray_share", "ModelFormatError",
           "read_json", "METADATA_NAME", "WEIGHTS_NAME", "CURVE_NAME", "VALIDATION_NAME", "read_metadata"]

FORMAT = "stereohead-pose-model"
FORMAT_VERSION = 1
METADATA_NAME = "model.json"
WEIGHTS_NAME = "model.safetensors"
CURVE_NAME = "learning_curve.png"
VALIDATION_NAME = "validation.json"
#: The paper's perceptrons and a small CNN to compare against (see stereohead/model/networks.py).
NETWORKS = ("mlp", "cnn")
#: Default channels of the CNN's three convolution blocks.
CNN_WIDTHS = (32, 64, 128)
#: Largest shift augmentation or test-time move, in pattern pixels.
MAX_SHIFT = 8


class ModelFormatError(UserError):
    """A model folder is corrupt, incomplete or of an unknown format."""


def check_shift(value, name: str) -> int:
    """``value`` as a move in whole pattern pixels in [0, MAX_SHIFT]; ValueError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SHIFT:
        raise UserError(f"{name} must be a whole number of pattern pixels in [0, {MAX_SHIFT}], got {value!r}")
    return value


#: The largest share of a ray's angle a model may record: a net that reports the pose against
#: the ray has a share of 1.
MAX_RAY_SHARE = 1.0


def check_ray_share(value) -> tuple[float, float]:
    """``{"pan": b, "tilt": b}`` (either may be left out: 0) as ``(pan, tilt)``; UserError otherwise."""
    if not isinstance(value, dict) or set(value) - {"pan", "tilt"}:
        raise UserError(f"ray_share must be an object with pan and tilt shares, got {value!r}")
    shares = []
    for name in ("pan", "tilt"):
        v = value.get(name, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not -MAX_RAY_SHARE <= v <= MAX_RAY_SHARE:
            raise UserError(f"ray_share {name} must be a number within +-{MAX_RAY_SHARE}, got {v!r}")
        shares.append(float(v))
    return shares[0], shares[1]


def read_json(path: Path, error: type[Exception], advice: str):
    """The JSON value in ``path``; ``error("PATH is not valid JSON (why)" + advice)`` when it is not JSON."""
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path} is not valid JSON ({exc}){advice}") from None


def read_metadata(folder: str | Path) -> dict:
    """The checked ``model.json`` of a model folder.

    Raises
    ------
    FileNotFoundError
        No such folder, or no ``model.json`` in it.
    ModelFormatError
        Not JSON, another format or version, or a missing section.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputNotFoundError(f"no model folder {folder}")
    path = folder / METADATA_NAME
    if not path.is_file():
        raise InputNotFoundError(f"{folder} holds no {METADATA_NAME}: not a stereohead model folder")
    metadata = read_json(path, ModelFormatError, ": corrupt model folder")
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
