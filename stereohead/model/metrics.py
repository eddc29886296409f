"""Pose error metrics in degrees (pan, tilt, roll in the order of :mod:`stereohead.pose`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stereohead.pose import ANGLES


def angle_errors(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Signed errors ``predicted - truth`` in degrees, (N, 3).

    Angles are not wrapped: pan, tilt and roll of a head stay well inside +-180 deg.
    """
    predicted = np.asarray(predicted, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if predicted.shape != truth.shape or predicted.ndim != 2 or predicted.shape[1] != 3:
        raise ValueError(f"predicted {predicted.shape} and true {truth.shape} poses must both be (N, 3)")
    return predicted - truth


def summarize_errors(errors: np.ndarray) -> dict[str, float]:
    """Mean absolute error, RMSE and the share within 10 degrees per angle, plus the count."""
    errors = np.asarray(errors, dtype=np.float64)
    out: dict[str, float] = {"n": int(len(errors))}
    for k, name in enumerate(ANGLES):
        e = errors[:, k] if len(errors) else np.array([np.nan])
        out[f"{name}_mae"] = float(np.mean(np.abs(e)))
        out[f"{name}_rmse"] = float(np.sqrt(np.mean(e ** 2)))
        out[f"{name}_within10"] = float(np.mean(np.abs(e) <= 10.0))
    return out


def error_table(errors: np.ndarray, groups: dict[str, Sequence]) -> list[dict]:
    """Error summaries of all samples and of every value of each grouping column.

    Parameters
    ----------
    errors : (N, 3) array
        Signed errors in degrees.
    groups : dict of str to sequence
        Per-sample labels, e.g. ``{"lighting": [...], "lux": [...]}``.

    Returns
    -------
    list of dict
        Rows ``{"group": name, "value": label, **summarize_errors(...)}``; the first
        row is ``{"group": "all", "value": ""}``.
    """
    errors = np.asarray(errors, dtype=np.float64)
    rows = [{"group": "all", "value": "", **summarize_errors(errors)}]
    for name, labels in groups.items():
        labels = np.asarray(labels)
        if len(labels) != len(errors):
            raise ValueError(f"group {name!r} has {len(labels)} labels for {len(errors)} errors")
        for value in sorted(set(labels.tolist())):
            rows.append({"group": name, "value": value, **summarize_errors(errors[labels == value])})
    return rows
