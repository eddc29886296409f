"""stereohead: synthetic stereo head-pose data and stereo head-pose estimation.

Conventions (defined once, in :mod:`stereohead.pose` and :mod:`stereohead.rig`):

* units: metres for lengths, degrees for angles at every public interface;
* camera frame: OpenCV (x right, y down, z forward), left camera = reference;
* head pose: (pan, tilt, roll) of the head relative to the left camera frame,
  see :func:`stereohead.pose.pose_to_matrix`;
* images: ``(rows, columns[, channels])`` numpy arrays, RGB channel order, uint8.
"""

__version__ = "0.1.0"

__all__ = ["Estimator", "EstimateResult", "StereoRig", "load_model"]

_LAZY = {"Estimator": ".estimator", "EstimateResult": ".estimator", "StereoRig": ".rig", "load_model": ".models"}


def __getattr__(name: str):
    # Imported on first use: ``import stereohead`` stays light (no torch, no OpenCV) for the CLI.
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(_LAZY[name], __name__), name)
