"""The validation record a model carries before it may run on a real camera (robot side, no torch).

``stereohead validate MODEL`` runs the full estimator over rendered people the
model never saw and, when it passes its thresholds, writes
``MODEL/validation.json``::

    {"format": "stereohead-validation", "version": 1, "passed": true,
     "model_weights_sha256": ..., "datasets": [{"path", "manifest_sha256", "rig", ...}],
     "thresholds": {...}, "results": {...metrics.json's overall figures...}, "created": ..., "versions": {...}}

:func:`check_validated` is what a camera run calls: it refuses a model whose
record is missing, failed, or was made for other weights.
"""

from __future__ import annotations

import os
from pathlib import Path

from stereohead.errors import UserError
from stereohead.model.folder import VALIDATION_NAME, read_json, read_metadata
from stereohead.rig import StereoRig

__all__ = ["NotValidatedError", "VALIDATION_FORMAT", "check_validated", "rig_differences", "validate_command"]

VALIDATION_FORMAT = "stereohead-validation"
VALIDATION_VERSION = 1


class NotValidatedError(UserError):
    """A model without a passing validation record for its weights."""


def validate_command(model_dir: str | os.PathLike) -> str:
    """The command that validates ``model_dir`` on the default suite."""
    return f"stereohead validate {model_dir}"


def check_validated(model_dir: str | os.PathLike) -> dict:
    """The passing validation record of ``model_dir``'s weights.

    Raises
    ------
    NotValidatedError
        No ``validation.json``, an unreadable one, a failed validation, or one made
        for other weights than the folder holds now; the message names the command
        that validates the model.
    """
    folder = Path(model_dir)
    metadata = read_metadata(folder)
    path = folder / VALIDATION_NAME
    hint = f"run `{validate_command(folder)}` first, or pass --unvalidated to run it anyway"
    if not path.is_file():
        raise NotValidatedError(f"{folder} has no {VALIDATION_NAME}: the model was never validated; {hint}")
    record = read_json(path, NotValidatedError, f"; {hint}")
    if not isinstance(record, dict) or record.get("format") != VALIDATION_FORMAT:
        raise NotValidatedError(f"{path} is not a {VALIDATION_FORMAT!r} record; {hint}")
    if record.get("passed") is not True:
        raise NotValidatedError(f"{path} records a failed validation; {hint}")
    if record.get("model_weights_sha256") != metadata["weights"].get("sha256"):
        raise NotValidatedError(f"{path} was made for other weights than {folder} holds now; {hint}")
    return record


def rig_differences(record: dict, rig: StereoRig, tolerance: float = 0.10) -> list[str]:
    """Where ``rig`` differs from every rig the model was validated with by more than ``tolerance``.

    Compares the baseline and the focal length (pixels, scaled to the camera's
    image width, so a 640x480 validation rig matches a 320x240 camera of the
    same optics). Returns one line per difference; empty when some validated rig
    is within the tolerance on both.
    """
    rigs = [StereoRig.from_dict(d["rig"]) for d in record.get("datasets", []) if isinstance(d, dict) and "rig" in d]
    if not rigs:
        return ["the validation record names no rig"]
    best = None
    for v in rigs:
        focal = v.fx * rig.width / v.width
        diffs = []
        if abs(rig.baseline - v.baseline) > tolerance * v.baseline:
            diffs.append(f"baseline {rig.baseline:.3f} m against {v.baseline:.3f} m validated")
        if abs(rig.fx - focal) > tolerance * focal:
            diffs.append(f"focal length {rig.fx:.1f} px against {focal:.1f} px validated (at {rig.width} px wide)")
        if best is None or len(diffs) < len(best):
            best = diffs
    return best
