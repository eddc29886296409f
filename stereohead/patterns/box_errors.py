"""The detector's box error, measured on full frames, to give window renders detector-like crops.

Nets trained on the estimator's own boxes as well as on ground-truth boxes are
better on the estimator's crops, but head windows (``stereohead render --window
head``) hold no full frame to run the detector on. Instead the detector's error is
measured once on full-frame renders of training people
(:func:`stereohead.patterns.build.measure_box_errors`):
for every head it finds, the offset of its box's centre from the ground-truth box's,
as a share of the true width and height, and the log ratios of the sizes. A
pattern set with ``crop="jitter"`` then crops each window's ground-truth box moved
and scaled by one of these errors, drawn for the sample (:func:`jittered_box`).

The errors are kept as the measured list, not as a fitted law, so that their joint
distribution (a box too tall is often too low as well) comes along.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stereohead.errors import InputNotFoundError, UserError

__all__ = ["BoxErrors", "box_error", "jittered_box", "load_box_errors", "DEFAULT_BOX_ERRORS"]

#: The errors of the default detector measured on full-frame renders of training people, shipped
#: with the package (the command that made it is in the file).
DEFAULT_BOX_ERRORS = Path(__file__).with_name("box_errors.json")


#: A detection whose centre is off by more than this share of the true box, or whose size is off by
#: more than this log ratio (a factor of 2), is a false detection, not a box error.
FALSE_CENTRE = 0.5
FALSE_LOG_SIZE = float(np.log(2.0))


@dataclass(frozen=True)
class BoxErrors:
    """Measured box errors of a detector.

    Attributes
    ----------
    errors : (N, 4) float
        Per detected head: ``dx, dy`` (centre offset over the true width / height) and
        ``log(w / w_true), log(h / h_true)``.
    found : int
        Heads found on their own box (N, false detections left out), of ``heads`` with a
        ground-truth box.
    heads : int
    detector : str
        The detection method.
    source : list of str
        The rendered datasets measured on.
    command : str
        The command that measured them.
    """

    errors: np.ndarray
    found: int
    heads: int
    detector: str = "disparity"
    source: list = field(default_factory=list)
    command: str = ""

    def __post_init__(self) -> None:
        e = np.asarray(self.errors, np.float64)
        if e.ndim != 2 or e.shape[1] != 4 or not len(e) or not np.all(np.isfinite(e)):
            raise ValueError("box errors must be a non-empty (N, 4) array of finite numbers")

    def summary(self) -> dict:
        """Median and 90th percentile of the absolute centre and size errors, and the share found."""
        e = np.abs(np.asarray(self.errors))
        names = ("centre_x", "centre_y", "log_width", "log_height")
        return {"found_share": self.found / max(self.heads, 1),
                **{f"{n}_median": float(np.median(e[:, k])) for k, n in enumerate(names)},
                **{f"{n}_p90": float(np.percentile(e[:, k], 90)) for k, n in enumerate(names)}}

    def to_dict(self) -> dict:
        """Plain data (rounded to 1e-4) for a file or a pattern manifest."""
        return {"detector": self.detector, "found": int(self.found), "heads": int(self.heads),
                "source": list(self.source), "command": self.command,
                "errors": np.round(np.asarray(self.errors, np.float64), 4).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "BoxErrors":
        """Inverse of :meth:`to_dict`."""
        return cls(np.asarray(d["errors"], np.float64), int(d["found"]), int(d["heads"]), str(d["detector"]),
                   list(d.get("source", [])), str(d.get("command", "")))

    def save(self, path: str | os.PathLike) -> Path:
        """Write the errors as JSON; returns the path."""
        path = Path(path)
        d = self.to_dict()
        rows = ",\n  ".join(json.dumps(e) for e in d.pop("errors"))  # one box error a line
        head = json.dumps(d, indent=1)[:-2]
        path.write_text(f'{head},\n "errors": [\n  {rows}\n ]\n}}\n')
        return path


def load_box_errors(path: str | os.PathLike | None = None) -> BoxErrors:
    """Box errors from a file written by :meth:`BoxErrors.save` (default: :data:`DEFAULT_BOX_ERRORS`)."""
    path = Path(path) if path is not None else DEFAULT_BOX_ERRORS
    if not path.is_file():
        raise InputNotFoundError(f"box error file {path} does not exist (stereohead patterns --measure-box-errors "
                                "writes one)")
    try:
        return BoxErrors.from_dict(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{path} is not a box error file: {exc}") from exc


def box_error(box, truth) -> np.ndarray:
    """The error ``(dx, dy, log w ratio, log h ratio)`` of ``box`` against ``truth`` (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    t0, u0, t1, u1 = (float(v) for v in truth)
    tw, th = t1 - t0, u1 - u0
    return np.array([(x0 + x1 - t0 - t1) / (2 * tw), (y0 + y1 - u0 - u1) / (2 * th),
                     np.log((x1 - x0) / tw), np.log((y1 - y0) / th)])


def jittered_box(truth, errors: BoxErrors, rng: np.random.Generator, limits: tuple[int, int]) -> np.ndarray:
    """``truth`` (x0, y0, x1, y1) moved and scaled by one measured error drawn with ``rng``.

    The box is clipped to an image of ``limits = (width, height)``.
    """
    dx, dy, lw, lh = np.asarray(errors.errors)[int(rng.integers(len(errors.errors)))]
    t0, u0, t1, u1 = (float(v) for v in truth)
    tw, th = t1 - t0, u1 - u0
    cx, cy = 0.5 * (t0 + t1) + dx * tw, 0.5 * (u0 + u1) + dy * th
    w, h = tw * np.exp(lw), th * np.exp(lh)
    box = np.round([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]).astype(np.int64)
    box[[0, 2]] = np.clip(box[[0, 2]], 0, limits[0])
    box[[1, 3]] = np.clip(box[[1, 3]], 0, limits[1])
    if box[2] - box[0] < 2 or box[3] - box[1] < 2:
        return np.asarray(truth, np.int32)
    return box.astype(np.int32)
