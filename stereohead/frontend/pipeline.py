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

from stereohead.frontend.detect import DEFAULT_DETECTOR, DETECTORS, make_detector
from stereohead.frontend.detect.base import HeadDetection
from stereohead.frontend.fusion import PatternFusion
from stereohead.frontend.pattern import DEFAULT_ANCHOR, check_anchor, check_kind, extract_pattern
from stereohead.frontend.refine import refine_disparity
from stereohead.frontend.stereo import (
    DisparityMap,
    StereoSettings,
    compute_disparity,
    depth_from_disparity,
    nearest_depth,
)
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
    """

    dmap: DisparityMap
    depth: np.ndarray
    detection: HeadDetection
    pattern: np.ndarray | None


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
    fuse : int
        Frames over which the depth channel is averaged (:class:`~stereohead.frontend.fusion.PatternFusion`);
        1 (default) gives single-frame patterns, as pattern datasets hold.
    distance : (lo, hi), optional
        Camera-to-head band the front end must work in, metres: the default search range
        reaches its nearest face (:func:`~stereohead.frontend.stereo.nearest_depth`), and the
        detector takes the band's options (``band_options``, for the disparity method: it
        looks beyond the far end, and a near band lowers its texture threshold). None: heads
        1.4 m or farther, up to 5 m.
    **detector_options
        Passed to the detector's constructor.

    Notes
    -----
    The detector may adapt over a sequence (the skin colour model does), and so does
    the depth fusion; call :meth:`reset` when a new sequence or person starts. A frame
    without a head restarts the fusion.
    """

    def __init__(self, rig: StereoRig, stereo: StereoSettings | None = None,
                 detector: str = DEFAULT_DETECTOR, kind: str = "depth+gray", anchor: str = DEFAULT_ANCHOR,
                 fuse: int = 1, distance: tuple[float, float] | None = None, **detector_options):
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
        # Only the depth channel is fused; a gray-only pattern has none.
        channels = check_kind(kind)
        self.fusion = PatternFusion(fuse, depth_channel=channels.index("depth")) if "depth" in channels else None
        self.detector = make_detector(detector, rig, **detector_options)

    def reset(self) -> None:
        """Forget what the detector and the depth fusion adapted to (start of a new sequence)."""
        self.detector.reset()
        if self.fusion is not None:
            self.fusion.reset()

    def disparity(self, left: np.ndarray, right: np.ndarray) -> DisparityMap:
        """Disparity of a pair from this rig, checked against its image size."""
        expected = (self.rig.height, self.rig.width)
        for name, image in (("left", left), ("right", right)):
            if np.shape(image)[:2] != expected:
                raise ValueError(f"{name} image is {np.shape(image)[1]}x{np.shape(image)[0]}, the rig's "
                                 f"calibration is for {self.rig.width}x{self.rig.height}")
        return compute_disparity(left, right, settings=self.stereo, orientation=self.rig.orientation)

    def process(self, left: np.ndarray, right: np.ndarray, timings: dict | None = None) -> FrontEndResult:
        """Run the front end on one rectified pair (uint8 RGB or gray, the rig's size).

        ``timings``, if given, receives the milliseconds spent in ``disparity``
        (matching), ``detection`` and ``pattern`` (refinement, depth and pattern).
        """
        t0 = time.perf_counter()
        dmap = self.disparity(left, right)
        t1 = time.perf_counter()
        detection = self.detector.detect(left, dmap)
        t2 = time.perf_counter()
        pattern = None
        if detection.found:
            depth, pattern = self.pattern_at(left, right, dmap, detection.box)
            if self.fusion is not None:
                pattern = self.fusion.update(pattern)
        else:
            depth = depth_from_disparity(dmap.disparity, self.rig)
            if self.fusion is not None:
                self.fusion.reset()
        if timings is not None:
            timings.update(disparity=1e3 * (t1 - t0), detection=1e3 * (t2 - t1),
                           pattern=1e3 * (time.perf_counter() - t2))
        return FrontEndResult(dmap, depth, detection, pattern)

    def pattern_at(self, left: np.ndarray, right: np.ndarray, dmap: DisparityMap,
                   box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth and pattern of the head in ``box`` (x0, y0, x1, y1, exclusive ends) of a matched pair.

        The one chain from a match to a pattern: sub-pixel refinement in the box
        (detection works on the raw match), depth, pattern. :meth:`process` calls it
        with the detector's box; pattern datasets of ground-truth crops with the
        rendered box.

        Returns
        -------
        depth : (H, W) float32
            Left-camera depth in metres (NaN where invalid), refined in and around the box.
        pattern : (C, 32, 24) float32
            The pattern of this front end's ``kind`` (not fused over frames).
        """
        disparity = dmap.disparity
        if self.stereo.refine_window:
            disparity = refine_disparity(left, right, dmap.disparity, box, self.stereo, self.rig.orientation)
        depth = depth_from_disparity(disparity, self.rig)  # once a frame, from the disparity the pattern reads
        return depth, extract_pattern(left, depth, box, self.kind, anchor=self.anchor)
