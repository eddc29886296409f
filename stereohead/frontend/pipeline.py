"""The estimator's front end: a rectified stereo pair in, a head pattern out.

Disparity (:mod:`stereohead.frontend.stereo`), head detection (:mod:`stereohead.frontend.detect`)
and pattern extraction (:mod:`stereohead.frontend.pattern`) composed for one camera: the
same code runs on rendered validation pairs and on a real rig, and never sees
ground truth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from stereohead.errors import UserError
from stereohead.frontend.aim import DEFAULT_AIM, Aim, check_aim
from stereohead.frontend.detect import DEFAULT_DETECTOR, DETECTORS, make_detector
from stereohead.frontend.detect.base import HeadDetection
from stereohead.frontend.fusion import PatternFusion
from stereohead.frontend.pattern import DEFAULT_ANCHOR, check_anchor, check_kind, extract_pattern
from stereohead.frontend.refine import refine_disparity
from stereohead.frontend.residual import CalibrationResidual, ResidualPool, estimate_residual, undo_residual
from stereohead.frontend.stereo import (
    DisparityMap,
    StereoSettings,
    compute_disparity,
    depth_from_disparity,
    nearest_depth,
    window_disparity,
)
from stereohead.frontend.track import TrackSettings, head_window
from stereohead.rig import StereoRig

__all__ = ["FrontEnd", "FrontEndResult"]


@dataclass(frozen=True)
class FrontEndResult:
    """What the front end makes of one stereo pair.

    Attributes
    ----------
    dmap : DisparityMap
        Disparity (pixels, NaN invalid) and matching confidence of the left image.
    depth : (H, W) float32
        Left-camera depth in metres, NaN where the disparity is invalid; in and around
        the head box from the refined disparity (``StereoSettings.refine_window``).
    detection : HeadDetection
        The head found (or ``found=False``).
    pattern : (C, 32, 24) float32 or None
        The network input of the detected head; None when no head was found.
    tracked : bool
        The head was found in a window about the last frame's head (``track``), not by a
        full detection; ``dmap`` then holds disparity in that window only.
    aim : (3, 3) array or None
        For ``aim="head"``: the rotation from the camera aimed at the head, whose view the
        pattern is, to the camera (:func:`~stereohead.frontend.aim.camera_pose` turns a pose
        against it back); None for ``aim="camera"`` or when no head was found.
    residual : CalibrationResidual or None
        The calibration residual of the camera (``align_rows``): measured on each full
        detection and pooled over the sequence so far
        (:class:`~stereohead.frontend.residual.ResidualPool`); the second view was matched
        with it undone where it moves a pixel at least
        :data:`~stereohead.frontend.residual.MIN_SHIFT_PX`. None without ``align_rows``.
    """

    dmap: DisparityMap
    depth: np.ndarray
    detection: HeadDetection
    pattern: np.ndarray | None
    tracked: bool = False
    aim: np.ndarray | None = None
    residual: CalibrationResidual | None = None


class FrontEnd:
    """Stereo pair -> disparity -> head detection -> pattern, for one rig.

    Parameters
    ----------
    rig : StereoRig
        Calibration of the (rectified) pair; its orientation selects how pairs are matched.
    stereo : StereoSettings, optional
        Matcher settings (default:
        :meth:`StereoSettings.for_rig(rig) <stereohead.frontend.stereo.StereoSettings.for_rig>`,
        the search range the rig's heads need).
    detector : str
        Head detection method, a key of :data:`stereohead.frontend.detect.DETECTORS`.
    kind : {"gray", "depth", "depth+gray"}
        Channels of the patterns produced.
    anchor : str
        Depth anchor of the patterns (:data:`stereohead.frontend.pattern.ANCHORS`); it must be
        the one the pose network was trained with (``"percentile"`` for nets trained on
        pattern datasets whose manifest records no anchor).
    aim : {"camera", "head"}
        The frame of the patterns (:mod:`stereohead.frontend.aim`): the crop as the camera
        sees it (default), or the view of a virtual camera aimed at the head, against which
        a network trained on such patterns gives the pose; also the one it was trained with.
    fuse : int
        Frames over which the depth channel is averaged (:class:`~stereohead.frontend.fusion.PatternFusion`);
        1 (default) gives single-frame patterns, as pattern datasets hold.
    distance : (lo, hi), optional
        Camera-to-head band the front end must work in, metres: the default search range
        reaches its nearest face (:func:`~stereohead.frontend.stereo.nearest_depth`), and the
        detector takes the band's options (``band_options``, for the disparity method: it
        looks beyond the far end, and a near band lowers its texture threshold). None: heads
        1.4 m or farther, up to 5 m.
    track : bool or TrackSettings
        Follow a found head between full detections (:mod:`stereohead.frontend.track`):
        the next frames match and search only a window about it, which costs a
        fraction of a full frame. False (default): every frame is a full detection, as
        for random poses. True takes :class:`TrackSettings`' defaults. Needs a detector
        that can search a window of the frame (``searches_windows``: the disparity method).
    align_rows : bool
        Measure the residual a real calibration leaves between the rectified views (rows a
        pixel or two apart, a small rotation: :mod:`stereohead.frontend.residual`) on each
        full detection, pool it over the sequence (until :meth:`reset`) and undo it in the
        second view before matching (default). A perfectly rectified pair measures none and
        is matched as it is.
    **detector_options
        Passed to the detector's constructor.

    Notes
    -----
    The detector may adapt over a sequence (the skin colour model does), and so do
    the depth fusion and the tracking; call :meth:`reset` when a new sequence or person
    starts. A frame without a head restarts the fusion.
    """

    def __init__(self, rig: StereoRig, stereo: StereoSettings | None = None,
                 detector: str = DEFAULT_DETECTOR, kind: str = "depth+gray", anchor: str = DEFAULT_ANCHOR,
                 fuse: int = 1, distance: tuple[float, float] | None = None,
                 track: bool | TrackSettings = False, aim: str = DEFAULT_AIM, align_rows: bool = True,
                 **detector_options):
        if not isinstance(rig, StereoRig):
            raise TypeError(f"rig must be a StereoRig, got {type(rig).__name__}")
        self.rig = rig
        self.distance = None if distance is None else tuple(float(d) for d in distance)
        self.stereo = stereo if stereo is not None else StereoSettings.for_rig(rig, nearest_depth(distance))
        band_options = getattr(DETECTORS.get(detector), "band_options", None)
        if distance is not None and band_options is not None:  # a method tuned to the working distance
            detector_options = {**band_options(self.distance), **detector_options}
        self.kind = kind
        self.anchor = check_anchor(anchor)
        self.aim = check_aim(aim)
        # Only the depth channel is fused; a gray-only pattern has none.
        channels = check_kind(kind)
        self.fusion = PatternFusion(fuse, depth_channel=channels.index("depth")) if "depth" in channels else None
        self.detector = make_detector(detector, rig, **detector_options)
        if track is True:
            track = TrackSettings()
        if track is not False and not isinstance(track, TrackSettings):
            raise ValueError(f"track must be a bool or a TrackSettings, not {track!r}")
        if track and not self.can_track(detector):
            raise ValueError(f"the {detector!r} detector cannot search a window of the frame; track needs "
                             "the disparity detector")
        self.track = track or None
        self._detector_name = detector
        # A window holds the head last seen. Where no mass in it holds one, its face cue (if the
        # settings ask) looks at the window rather than a full detection at the whole frame.
        self._window_options = dict(detector_options)
        if self.track is not None and not self.track.face_cue:
            self._window_options["face_cue"] = False
        self._last: tuple[np.ndarray, float] | None = None
        self._tracked_frames = 0
        self.align_rows = bool(align_rows)
        self._residual: CalibrationResidual | None = None
        self._residuals = ResidualPool()

    @staticmethod
    def can_track(detector: str) -> bool:
        """Whether a head found by ``detector`` (a key of ``DETECTORS``) can be followed (``searches_windows``)."""
        return bool(getattr(DETECTORS.get(detector), "searches_windows", False))

    def reset(self) -> None:
        """Forget what the detector and the depth fusion adapted to (start of a new sequence)."""
        self.detector.reset()
        if self.fusion is not None:
            self.fusion.reset()
        self._last, self._tracked_frames = None, 0
        self._residual = None
        self._residuals.reset()

    def _check_size(self, left: np.ndarray, right: np.ndarray) -> None:
        expected = (self.rig.height, self.rig.width)
        for name, image in (("left", left), ("right", right)):
            if np.shape(image)[:2] != expected:
                raise UserError(f"{name} image is {np.shape(image)[1]}x{np.shape(image)[0]}, the rig's "
                                 f"calibration is for {self.rig.width}x{self.rig.height}")

    def disparity(self, left: np.ndarray, right: np.ndarray, scale: int = 1) -> DisparityMap:
        """Disparity of a pair from this rig, checked against its image size.

        ``scale`` 2 or 4 matches the whole pair at ``1 / scale`` size over the full search
        (:func:`~stereohead.frontend.stereo.window_disparity` of the whole frame).
        """
        self._check_size(left, right)
        if scale == 1:
            return compute_disparity(left, right, settings=self.stereo, orientation=self.rig.orientation)
        return window_disparity(left, right, (0, 0, self.rig.width, self.rig.height), self.stereo.num_disparities,
                                scale=scale, settings=self.stereo, orientation=self.rig.orientation)

    def measure_residual(self, left: np.ndarray, right: np.ndarray) -> CalibrationResidual:
        """The calibration residual between the views of a pair from this rig (:func:`estimate_residual`)."""
        self._check_size(left, right)
        return estimate_residual(left, right, self.stereo.num_disparities, self.rig.orientation)

    def aligned(self, right: np.ndarray, residual: CalibrationResidual | None) -> np.ndarray:
        """``right`` with ``residual`` undone, or as it is where it is not worth undoing (``worth_undoing``)."""
        if residual is None or not residual.worth_undoing((self.rig.width, self.rig.height)):
            return right
        return undo_residual(right, residual, self.rig.orientation)

    def process(self, left: np.ndarray, right: np.ndarray, timings: dict | None = None) -> FrontEndResult:
        """Run the front end on one rectified pair (uint8 RGB or gray, the rig's size).

        ``timings``, if given, receives the milliseconds spent in ``alignment`` (the
        calibration residual measured and undone, ``align_rows``), ``disparity``
        (matching), ``detection`` and ``pattern`` (refinement, depth and pattern).
        With ``track``, a frame after one with a head searches a window about it first.
        """
        follow = self.track is not None and self._last is not None and self._tracked_frames < self.track.redetect_every
        recorded = right
        if self.align_rows:
            t0 = time.perf_counter()
            if not follow:  # the residual is the rig's: a followed window keeps the one measured last
                self._residual = self._residuals.update(self.measure_residual(left, recorded))
            right = self.aligned(recorded, self._residual)
            if timings is not None:
                timings["alignment"] = 1e3 * (time.perf_counter() - t0)
        if follow:
            result = self._process_window(left, right, timings)
            if result is not None:
                self._tracked_frames += 1
                return result
            if self.align_rows:  # the head was lost: the full detection measures too
                self._residual = self._residuals.update(self.measure_residual(left, recorded))
                right = self.aligned(recorded, self._residual)
        result = self._process_frame(left, right, timings)
        self._tracked_frames = 0
        return result

    def _process_frame(self, left: np.ndarray, right: np.ndarray, timings: dict | None) -> FrontEndResult:
        """A full detection: the whole frame matched and searched."""
        t0 = time.perf_counter()
        dmap = self.disparity(left, right, self._redetect_scale())
        t1 = time.perf_counter()
        detection = self.detector.detect(left, dmap)
        return self._finish(left, right, dmap, detection, (t0, t1, time.perf_counter()), timings, tracked=False)

    def _redetect_scale(self) -> int:
        """1 / the size a full detection matches the frame at: 1/2 after a large followed head (``coarse_redetect``)."""
        if self.track is None or not self.track.coarse_redetect or self._last is None:
            return 1
        _, _, scale = head_window(*self._last, self.rig, self.track, self.stereo.num_disparities)
        return min(scale, 2)

    def _process_window(self, left: np.ndarray, right: np.ndarray, timings: dict | None) -> FrontEndResult | None:
        """The head searched in a window about the last one; None where the window holds none."""
        self._check_size(left, right)
        t0 = time.perf_counter()
        window, reach, scale = head_window(*self._last, self.rig, self.track, self.stereo.num_disparities)
        dmap = window_disparity(left, right, window, reach, scale=scale, settings=self.stereo,
                                orientation=self.rig.orientation)
        t1 = time.perf_counter()
        x0, y0, x1, y1 = window
        detector = make_detector(self._detector_name, self.rig.cropped(window), **self._window_options)
        inside = detector.detect(left[y0:y1, x0:x1], DisparityMap(dmap.disparity[y0:y1, x0:x1],
                                                                 dmap.confidence[y0:y1, x0:x1]))
        if not inside.found:
            return None
        box = (inside.box + np.array([x0, y0, x0, y0], dtype=inside.box.dtype)).astype(inside.box.dtype)
        mask = np.zeros(dmap.disparity.shape, bool)
        mask[y0:y1, x0:x1] = inside.mask
        detection = HeadDetection(True, box, mask, inside.depth, inside.score, inside.method)
        return self._finish(left, right, dmap, detection, (t0, t1, time.perf_counter()), timings, tracked=True)

    def _finish(self, left: np.ndarray, right: np.ndarray, dmap: DisparityMap, detection: HeadDetection,
                clock: tuple[float, float, float], timings: dict | None, tracked: bool) -> FrontEndResult:
        """A frame's result from its match and detection.

        The detection's pattern (fused over frames), the stage timings from ``clock``
        (when matching, detection and the pattern started), and the head remembered for
        the next frame's window.
        """
        t0, t1, t2 = clock
        pattern = aim = None
        if detection.found:
            depth, pattern, aim = self.pattern_at(left, right, dmap, detection.box)
            if self.fusion is not None:
                pattern = self.fusion.update(pattern)
        else:
            depth = depth_from_disparity(dmap.disparity, self.rig)
            if self.fusion is not None:
                self.fusion.reset()
        if timings is not None:
            timings.update(disparity=1e3 * (t1 - t0), detection=1e3 * (t2 - t1),
                           pattern=1e3 * (time.perf_counter() - t2))
        self._last = (detection.box, detection.depth) if detection.found else None
        return FrontEndResult(dmap, depth, detection, pattern, tracked=tracked,
                              aim=None if aim is None else aim.rotation, residual=self._residual)

    def aim_at(self, box: np.ndarray, rig: StereoRig | None = None) -> Aim | None:
        """The virtual camera the pattern of the head in ``box`` is taken in (None for ``aim="camera"``).

        ``rig``: the rig of the images ``box`` is in, when they are a window of this front
        end's (:meth:`StereoRig.cropped <stereohead.rig.StereoRig.cropped>`); default the front end's rig.
        """
        return None if self.aim == "camera" else Aim.at_box(self.rig if rig is None else rig, box)

    def pattern_at(self, left: np.ndarray, right: np.ndarray, dmap: DisparityMap,
                   box: np.ndarray, rig: StereoRig | None = None) -> tuple[np.ndarray, np.ndarray, Aim | None]:
        """Depth, pattern and aim of the head in ``box`` (x0, y0, x1, y1, exclusive ends) of a matched pair.

        The one chain from a match to a pattern: sub-pixel refinement in the box
        (detection works on the raw match), depth, pattern. :meth:`process` calls it
        with the detector's box; pattern datasets of ground-truth crops with the
        rendered box. ``rig``: the rig of the images when they are a window of this front
        end's (the aimed camera's geometry needs it, see :meth:`aim_at`).

        Returns
        -------
        depth : (H, W) float32
            Left-camera depth in metres (NaN where invalid), refined in and around the box.
        pattern : (C, 32, 24) float32
            The pattern of this front end's ``kind`` (not fused over frames).
        aim : Aim or None
            The virtual camera the pattern is the view of (:meth:`aim_at`; None for ``aim="camera"``).
        """
        disparity = dmap.disparity
        if self.stereo.refine_window:
            disparity = refine_disparity(left, right, dmap.disparity, box, self.stereo, self.rig.orientation)
        depth = depth_from_disparity(disparity, self.rig)  # once a frame, from the disparity the pattern reads
        aim = self.aim_at(box, rig)
        return depth, extract_pattern(left, depth, box, self.kind, anchor=self.anchor, aim=aim), aim
