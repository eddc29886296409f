"""Pose networks (Seemann, Nickel and Stiefelhagen 2004): training, storage, evaluation, ONNX.

Three-layer perceptrons from 32x24 gray, depth or depth+gray patterns to the head
angles, one net per angle (or one joint net), trained by back-propagation, and a
small CNN to compare against (``network="cnn"``)::

    from stereohead.train import TrainConfig, train_pose_model, save_model, load_model, evaluate

    model = train_pose_model(patterns, poses, identities, TrainConfig(inputs="depth+gray"))
    save_model(model, "models/depth+gray")
    model = load_model("models/depth+gray")
    model.predict(patterns)            # (N, 3) pan, tilt, roll in degrees
    evaluate(model, patterns, poses)   # MAE and RMSE per angle

``stereohead train`` and ``stereohead export`` wrap these.

The names are imported on first use, so that :mod:`stereohead.train.config` (the
defaults the command line shows) loads without torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    ".config": ("TrainConfig", "OPTIMIZERS", "SCHEDULES", "NETWORKS"),
    ".core": ("train_pose_model", "split_identities", "evaluate"),
    ".model": ("PoseModel", "StackedMLP", "PoseCNN", "PoseEnsemble", "ensemble_models", "check_patterns"),
    ".io": ("save_model", "load_model", "ModelFormatError"),
    ".export": ("export_onnx", "OnnxMismatchError"),
    ".data": ("load_pattern_sets",),
    ".synthetic": ("synthetic_patterns",),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = list(_MODULE_OF)


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_MODULE_OF[name], __name__), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
