"""The head-pose estimator: a rectified stereo pair in, smoothed head angles out.

What runs on the robot, frame after frame: the front end (disparity, automatic
head detection, the pattern; :mod:`stereohead.frontend`), the pose network
(:mod:`stereohead.model.loading`, onnxruntime or PyTorch) or the network-free ``cog``
yaw (:mod:`stereohead.frontend.cog`), and a Kalman filter over time
(:mod:`stereohead.runtime.tracking`). Nothing here reads ground truth: "no head" is an
answer, not an exception.

::

    from stereohead import Estimator
    est = Estimator.load("models/dg", rig)      # rig: a StereoRig, a dataset, a rig or dataset path
    for left, right in frames:
        r = est.process(left, right)
        r.found, r.pan, r.tilt, r.roll, r.raw, r.box, r.depth, r.ms
    est.reset()                                 # a new sequence
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from stereohead.data.files import MANIFEST_NAME
from stereohead.errors import InputNotFoundError, UserError
from stereohead.frontend.aim import DEFAULT_AIM, box_ray_angles, camera_pose, layout_aim, remove_ray_share
from stereohead.frontend.cog import COG_CONFIDENCE, cog_yaw
from stereohead.frontend.detect import DEFAULT_DETECTOR
from stereohead.frontend.pattern import DEFAULT_ANCHOR
from stereohead.frontend.pipeline import FrontEnd, FrontEndResult
from stereohead.frontend.stereo import StereoSettings, morphological_feature, nearest_depth
from stereohead.frontend.track import TrackSettings
from stereohead.rig import StereoRig
from stereohead.runtime.coverage import CoverageMonitor, TrainedCamera
from stereohead.runtime.tracking import FilterSettings, PoseFilter

__all__ = ["Estimator", "EstimateResult", "METHODS", "BACKENDS", "CSV_COLUMNS", "RECOMMENDED_MODEL",
           "as_rig", "model_stereo_settings", "model_pattern_anchor",
           "model_pattern_aim"]

#: ``network``: the pose network on the pattern; ``cog``: the second paper's centre-of-gravity yaw (pan only).
METHODS = ("network", "cog")
#: How the network runs: ``auto`` takes onnxruntime (faster here, see docs/benchmarks.md), checked
#: against PyTorch when the model is loaded, and falls back to PyTorch without onnxruntime.
BACKENDS = ("auto", "onnx", "torch")
#: One row per frame of ``stereohead estimate``'s CSV.
CSV_COLUMNS = ("frame", "found", "predicted", "pan", "tilt", "roll", "raw_pan", "raw_tilt", "raw_roll",
               "x0", "y0", "x1", "y1", "depth_m", "ms")
#: The model that ships with the package (trained on renders only; its validation.json beside it).
RECOMMENDED_MODEL = Path(__file__).resolve().parents[1] / "pretrained" / "recommended"

_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class EstimateResult:
    """The estimator's answer for one frame.

    Attributes
    ----------
    found : bool
        A head was detected in this frame.
    predicted : bool
        No head in this frame; the angles are the filter's prediction through a short dropout.
    pan, tilt, roll : float
        Degrees in the project's convention (:mod:`stereohead.pose`), filtered when
        the filter is on; NaN when there is nothing to say (no head and no track;
        ``cog`` gives pan only).
    raw : (3,) float64
        This frame's own angles before the filter, in the camera's frame like the filtered
        ones (a model aimed at the head has had its answer turned back, a recorded ray share taken off);
        NaN when no head was found.
    box : (4,) int or None
        Head box ``x0, y0, x1, y1`` (exclusive ends) in the left image.
    depth : float
        Median head depth in metres (NaN when no head).
    ms : float
        Wall time spent on this frame.
    timings : dict
        Milliseconds in ``disparity``, ``detection``, ``pattern``, ``network`` and ``filter``.
    frontend : FrontEndResult
        Disparity, depth map, detection and pattern (for drawing and live views).
    """

    found: bool
    predicted: bool
    pan: float
    tilt: float
    roll: float
    raw: np.ndarray
    box: np.ndarray | None
    depth: float
    ms: float
    timings: dict = field(default_factory=dict)
    frontend: FrontEndResult | None = field(default=None, repr=False, compare=False)

    @property
    def angles(self) -> np.ndarray:
        """(3,) pan, tilt, roll in degrees."""
        return np.array([self.pan, self.tilt, self.roll])

    def row(self, frame: int) -> dict:
        """The result as one CSV row for frame ``frame`` (:data:`CSV_COLUMNS`; empty fields for what is unknown)."""
        def num(v: float, digits: int = 3) -> str:
            return "" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"

        box = [""] * 4 if self.box is None else [str(int(v)) for v in self.box]
        values = [str(frame), str(int(self.found)), str(int(self.predicted)),
                  num(self.pan), num(self.tilt), num(self.roll), *(num(v) for v in self.raw), *box,
                  num(self.depth, 4), num(self.ms, 2)]
        return dict(zip(CSV_COLUMNS, values))


def as_rig(source) -> StereoRig:
    """A :class:`StereoRig` from a rig, anything with a ``.rig`` (a dataset), a dataset folder or a rig file.

    Raises
    ------
    FileNotFoundError
        A path that does not exist.
    ValueError
        Anything else that holds no rig.
    """
    if isinstance(source, StereoRig):
        return source
    rig = getattr(source, "rig", None)
    if isinstance(rig, StereoRig):
        return rig
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.exists():
            raise InputNotFoundError(f"no rig file or dataset folder {path}")
        if path.is_dir():
            return _dataset_rig(path)
        from stereohead.camera.rigfile import load_rig

        return load_rig(path)
    raise UserError(f"cannot take a stereo rig from {type(source).__name__}; give a StereoRig, a dataset, "
                     "a dataset folder or a rig file")


def _dataset_rig(folder: Path) -> StereoRig:
    """The rig recorded in a rendered (or pattern) dataset's manifest."""
    manifest = folder / MANIFEST_NAME
    try:
        return StereoRig.from_dict(json.loads(manifest.read_text())["rig"])
    except FileNotFoundError:
        raise InputNotFoundError(f"{folder} holds no {MANIFEST_NAME}: not a dataset folder") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{manifest} records no usable rig ({exc})") from None


def _data_settings(training: dict) -> list:
    """The pattern-dataset settings of a model's training data (ensemble members' too)."""
    found = [d.get("settings") for d in training.get("data", []) if isinstance(d, dict)]
    for member in training.get("members", []):
        found += _data_settings(member)
    return found


def _agreed(values: list):
    return values[0] if values and all(v is not None and v == values[0] for v in values) else None


def model_stereo_settings(metadata: dict) -> StereoSettings | None:
    """The matcher settings of the patterns a model was trained on, when they are recorded and agree.

    The estimator matches with them, so that its depth patterns are made as the
    model's training patterns were. None when unrecorded (older models) or mixed.
    """
    stereo = _agreed([(s or {}).get("stereo") for s in _data_settings(metadata.get("training", {}) or {})])
    return None if stereo is None else StereoSettings.from_dict(stereo)


def _pattern_layouts(metadata: dict) -> list[dict | None]:
    """The pattern layout of each dataset a model was trained on (None where unrecorded)."""
    return [(s or {}).get("pattern") for s in _data_settings(metadata.get("training", {}) or {})]


def model_pattern_aim(metadata: dict) -> str | None:
    """The frame of the patterns a model was trained on (:mod:`stereohead.frontend.aim`; None: mixed).

    A model that records no patterns, or a pattern layout without an aim, is in the camera's
    frame, as all were before the choice.
    """
    aims = [layout_aim(layout) for layout in _pattern_layouts(metadata)]
    return _agreed(aims) if aims else DEFAULT_AIM


def model_pattern_anchor(metadata: dict) -> str | None:
    """The depth anchor of the patterns a model was trained on (None: unrecorded or mixed).

    Pattern datasets made before the anchor was recorded used the nearest-point
    percentile anchor, so a recorded pattern layout without one means ``"percentile"``.
    """
    return _agreed([None if layout is None else layout.get("anchor", "percentile")
                    for layout in _pattern_layouts(metadata)])


class Estimator:
    """Head pose from rectified stereo pairs of one rig, frame after frame.

    Parameters
    ----------
    rig : StereoRig (or a dataset, dataset folder or rig file, see :func:`as_rig`)
        The camera the pairs come from; pairs of another size are refused.
    model : PoseModel, optional
        The pose network (:func:`stereohead.model.loading.load_model`); required for
        ``method="network"``, not used by ``cog``.
    method : {"network", "cog"}
    filter : bool or FilterSettings
        Kalman filter over the angles (on by default: sequence use); False gives
        each frame's own angles.
    stereo : StereoSettings, optional
        Matcher settings; default: those the model's training patterns were made
        with (:func:`model_stereo_settings`), else the rig's defaults
        (:meth:`StereoSettings.for_rig`). The depth anchor and the patterns' frame likewise
        follow the model's patterns (:func:`model_pattern_anchor`, :func:`model_pattern_aim`):
        a model trained on patterns aimed at the head gives poses against that aim, which
        :meth:`process` turns back into the camera's frame.
    detector : str
        Head detector (``stereohead.frontend.detect.DETECTORS``).
    backend : {"auto", "onnx", "torch"}
        How the network runs (:data:`BACKENDS`).
    threads : int
        Threads for the network (onnxruntime intra-op, or PyTorch's).
    distance : (lo, hi), optional
        Camera-to-head band (m) to work in: the matcher searches as near as its faces
        (:func:`~stereohead.frontend.stereo.nearest_depth`). Default: the band the model
        covers (:attr:`TrainedCamera.band <stereohead.runtime.coverage.TrainedCamera.band>`:
        the one it was validated for, ``model.json``'s ``inference.distance``, else the one
        its training renders had), else heads 1.4 m or farther. A search range recorded
        with the model is fitted to that band on this rig, widened or narrowed; the part the model's
        patterns were matched with at full size stays matched at full size (``StereoSettings.full_size_range``).
    track : bool or TrackSettings, optional
        Follow the head between full detections, matching only a window about it
        (:mod:`stereohead.frontend.track`). Default: on with the filter (frames of one
        camera in order) where the detector can search a window, off without it (each
        frame alone).
    report : callable, optional
        Receives each message of the coverage check, once each: the rig is not the one the
        model was trained for, heads turn up outside its band, none is found at all in the
        first frames (default: a :class:`~stereohead.runtime.coverage.CoverageWarning`).
    align_rows : bool
        Measure the residual the rig's calibration left between the rectified views and undo
        it before matching (default; :class:`~stereohead.frontend.pipeline.FrontEnd`'s
        ``align_rows``). Each result's ``frontend.residual`` holds what was measured.
    """

    def __init__(self, rig, model=None, *, method: str = "network", filter: bool | FilterSettings = True,
                 stereo: StereoSettings | None = None, detector: str = DEFAULT_DETECTOR, backend: str = "auto",
                 threads: int = 1, distance: tuple[float, float] | None = None,
                 track: bool | TrackSettings | None = None, report: Callable[[str], None] | None = None,
                 align_rows: bool = True):
        if method not in METHODS:
            raise UserError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        if backend not in BACKENDS:
            raise UserError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        if method == "network" and model is None:
            raise UserError("method 'network' needs a model (or use method 'cog')")
        self.rig = as_rig(rig)
        self.method, self.model = method, model if method == "network" else None
        anchor = DEFAULT_ANCHOR
        trained = TrainedCamera(None, None)
        if self.model is not None:
            trained = TrainedCamera.from_metadata(self.model.metadata)
        band = distance if distance is not None else trained.band
        if self.model is not None and stereo is None:
            # the matcher the model's training patterns were made with, searching as near as this
            # rig's heads in the band come
            stereo = model_stereo_settings(self.model.metadata)
            needed = StereoSettings.for_rig(self.rig, nearest_depth(band)).max_disparity
            if stereo is not None and stereo.max_disparity != needed:  # recorded for another rig or band
                # The range the model's patterns were matched with at full size stays at full size, so
                # its heads are matched as in training (the nearer heads the rest is for are large);
                # a range the band does not need here is not searched.
                stereo = StereoSettings.from_dict({**stereo.to_dict(), "max_disparity": needed,
                                                   "full_size_range": min(stereo.full_size_disparities, needed)})
        aim = DEFAULT_AIM
        if self.model is not None:
            anchor = model_pattern_anchor(self.model.metadata) or DEFAULT_ANCHOR
            aim = model_pattern_aim(self.model.metadata)
            if aim is None:
                raise UserError("the model was trained on patterns of both frames (aim camera and head); "
                                "an estimator can take one view")
        kind = self.model.inputs if self.model is not None else "gray"
        if track is None:  # frames of one camera, one after another: what the filter is for too
            track = filter is not False and FrontEnd.can_track(detector)
        self.frontend = FrontEnd(self.rig, stereo, detector=detector, kind=kind, anchor=anchor, distance=band,
                                 track=track, aim=aim, align_rows=align_rows)
        nd = self.frontend.stereo.num_disparities
        self.coverage = CoverageMonitor(trained, self.rig, self.rig.disparity_focal * self.rig.baseline / nd,
                                        float(getattr(self.frontend.detector, "max_depth", math.inf)), nd,
                                        rig_path=str(rig) if isinstance(rig, (str, os.PathLike)) else None,
                                        report=report)
        self.coverage.check_rig()
        self.backend = "none" if self.model is None else self._choose_backend(backend, threads)
        settings = filter if isinstance(filter, FilterSettings) else FilterSettings()
        self.filter = PoseFilter(settings, n=3 if method == "network" else 1) if filter is not False else None

    @classmethod
    def load(cls, model_dir: str | os.PathLike | None, rig, **options) -> "Estimator":
        """An estimator for the model folder ``model_dir`` (None: the recommended model) and ``rig``.

        ``options`` are :class:`Estimator`'s keywords. With ``method="cog"`` no
        model is read.
        """
        if options.get("method", "network") == "cog":
            return cls(rig, None, **options)
        from stereohead.model.loading import load_model

        return cls(rig, load_model(resolve_model_dir(model_dir)), **options)

    def _choose_backend(self, backend: str, threads: int) -> str:
        self._predict = None
        if backend in ("auto", "onnx"):
            try:
                self._predict = self.model.onnx_predictor(threads=threads)
                return "onnx"
            except ModuleNotFoundError:
                if backend == "onnx":
                    raise UserError("backend 'onnx' needs onnxruntime (pip install onnxruntime)") from None
        import torch

        model = self.model

        def predict(patterns: np.ndarray) -> np.ndarray:
            # torch's thread count is process-wide: set it for this call only, so that an
            # estimator does not change how the rest of the program computes
            before = torch.get_num_threads()
            torch.set_num_threads(threads)
            try:
                return model.predict(patterns)
            finally:
                torch.set_num_threads(before)

        self._predict = predict
        return "torch"

    def reset(self) -> None:
        """Start a new sequence: the filter's track and the detector's adaptation are dropped."""
        self.frontend.reset()
        if self.filter is not None:
            self.filter.reset()

    def process(self, left: np.ndarray, right: np.ndarray) -> EstimateResult:
        """Estimate the head pose in one rectified pair (uint8 RGB or gray, the rig's size).

        Raises
        ------
        ValueError
            Images of another size than the rig's, or a left and right of different sizes.
        """
        t0 = time.perf_counter()
        timings: dict = {}
        front = self.frontend.process(left, right, timings)
        det = front.detection
        self.coverage.update(bool(det.found), float(det.depth))
        self.coverage.check_residual(front.residual)
        t1 = time.perf_counter()
        raw = _NAN3.copy()
        if det.found:
            if self.method == "network":
                raw = self._predict(front.pattern[None])[0].astype(np.float64)
                if front.aim is not None:  # the pose against the camera aimed at the head, in the camera's frame
                    raw = camera_pose(raw, front.aim)
                if any(self.model.ray_share):  # the part of the head's angle off the axis the nets report into it
                    raw = remove_ray_share(raw, box_ray_angles(self.rig, det.box), self.model.ray_share)
            else:
                feature = morphological_feature(front.dmap, COG_CONFIDENCE)
                raw[0] = cog_yaw(feature, det.box, head_mask=det.mask)
        t2 = time.perf_counter()
        timings["network"] = 1e3 * (t2 - t1)
        measured = raw if self.method == "network" else raw[:1]
        predicted = False
        if self.filter is None:
            angles = raw
        else:
            out = self.filter.update(measured if np.isfinite(measured).all() else None)
            predicted = out.predicted
            angles = _NAN3.copy()
            if out.angles is not None:
                angles[:len(out.angles)] = out.angles
        timings["filter"] = 1e3 * (time.perf_counter() - t2)
        return EstimateResult(found=bool(det.found), predicted=predicted, pan=float(angles[0]),
                              tilt=float(angles[1]), roll=float(angles[2]), raw=raw,
                              box=None if det.box is None else np.asarray(det.box).copy(), depth=float(det.depth),
                              ms=1e3 * (time.perf_counter() - t0), timings=timings, frontend=front)


def resolve_model_dir(model_dir: str | os.PathLike | None) -> Path:
    """``model_dir``, or the recommended model when None; FileNotFoundError when it is missing."""
    if model_dir is None:
        if not (RECOMMENDED_MODEL / "model.json").is_file():
            raise InputNotFoundError(f"this install has no recommended model ({RECOMMENDED_MODEL}); "
                                    "name one with --model")
        return RECOMMENDED_MODEL
    return Path(model_dir)

