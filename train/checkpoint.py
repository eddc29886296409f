"""Training that resumes: the loop's whole state after each epoch, in one file beside the model.

A long training (tens of thousands of patterns, hours on a CPU) is stopped by a closed session
as often as it ends. :func:`~stereohead.train.core.train_pose_model` given a ``checkpoint`` path
writes there, after every epoch, everything the next epoch depends on: the net, the best net so
far, the optimiser and learning-rate schedule, the random generator's state, the history and the
seconds spent. Run again with the same data and settings, it goes on from the epoch after the last
one written, and the weights it ends with are those of an uninterrupted run (the same draws in
the same order). The checkpoint holds a fingerprint of the settings and the data; one of another
training is refused rather than continued.

The file is written to a temporary sibling and renamed into place, so a stop while writing leaves
the previous epoch's checkpoint whole. ``stereohead train`` keeps it in the model folder
(:data:`CHECKPOINT_NAME`) until the finished model replaces the folder.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

from stereohead.errors import UserError

__all__ = ["CHECKPOINT_NAME", "is_checkpoint_file", "training_fingerprint", "save_checkpoint", "load_checkpoint"]

#: The checkpoint's file name inside a model folder that ``stereohead train`` is writing.
CHECKPOINT_NAME = "train-checkpoint.pt"


def _partial(path: Path) -> Path:
    """Where a checkpoint is written before it is renamed into place."""
    return path.with_name(f".{path.name}.tmp")


def is_checkpoint_file(name: str) -> bool:
    """Whether a model folder's entry ``name`` is a training checkpoint (or one being written)."""
    return name in (CHECKPOINT_NAME, _partial(Path(CHECKPOINT_NAME)).name)


def training_fingerprint(config: dict, patterns: np.ndarray, poses: np.ndarray, identities: np.ndarray) -> str:
    """SHA-256 of a training's settings and data: what a checkpoint must match to be continued.

    ``config`` is :meth:`TrainConfig.to_dict <stereohead.train.config.TrainConfig.to_dict>` (the
    device left out: a training may go on on another device); the data enter by their bytes.
    """
    digest = hashlib.sha256()
    settings = {k: v for k, v in config.items() if k != "device"}
    digest.update(json.dumps(settings, sort_keys=True, default=str).encode())
    for array in (patterns, poses, identities):
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(memoryview(array).cast("B"))
    return digest.hexdigest()


def save_checkpoint(path: str | os.PathLike, fingerprint: str, state: dict) -> None:
    """Write ``state`` (tensors, numbers, strings; lists and dicts of them) and ``fingerprint``, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _partial(path)
    torch.save({"fingerprint": fingerprint, **state}, tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike, fingerprint: str) -> dict | None:
    """The state saved at ``path`` (None where there is none); a UserError for another training's or a broken one."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: say which, keep it for the user to look at
        raise UserError(f"{path} is not a readable training checkpoint ({type(exc).__name__}: {exc}); "
                        "remove it to train from the start") from exc
    if not isinstance(state, dict) or state.get("fingerprint") != fingerprint:
        raise UserError(f"{path} is the checkpoint of another training (other settings or data); train into "
                        "a new folder, or remove it (stereohead train --overwrite) to start again")
    return state
