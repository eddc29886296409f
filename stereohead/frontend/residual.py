"""The residual of a real calibration, measured on each pair and undone before matching.

A rectified pair from a real calibration is never exactly rectified: its rows stay a
fraction of a pixel to a couple of pixels apart, and a small rotation between the
views remains (the render side draws both, :mod:`stereohead.render.camera_effects`).
Semi-global matching searches along rows only, so the residual blurs the disparity,
most where a head is small and far. Both are properties of the rig and can be
measured from the pair itself: points of the first view found again in the second
(pyramidal Lucas-Kanade) lie on the same row in a
rectified pair, so their vertical displacement is the residual. A straight-line fit
of it across the image gives the row offset (at the frame's centre) and the rotation
(its slope), which :func:`undo_residual` takes back out of the second view.

The map is the one the renderer draws with (:func:`residual_matrix`): a point ``p`` of
the ideal second view appears at ``R (p - c) + c + (0, row_offset)``, ``c`` the frame's
centre. A vertical rig (second camera below) is handled as the matcher handles it,
turned a quarter so that its epipolar lines are rows.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from stereohead.frontend.stereo import _ORIENTATIONS, _to_gray

__all__ = ["CalibrationResidual", "ResidualPool", "estimate_residual", "residual_matrix", "residual_warp",
           "undo_residual"]

# A fit on fewer inlier matches than this, or whose offset is less certain than this (its
# standard error, pixels: dim, low-texture frames), measures nothing; a residual that moves no
# pixel MIN_SHIFT_PX is left alone.
MIN_POINTS = 30
MAX_STANDARD_ERROR_PX = 0.06
MIN_SHIFT_PX = 0.1
SIGNIFICANCE = 3.0
# Measurements a sequence's residual is the median of (the newest).
POOLED_MEASUREMENTS = 25
# Displacements along the columns this far beyond the search range, or across rows beyond
# _MAX_ROW_PX, are mismatches, not the residual.
_MARGIN_PX = 2.0
_MAX_ROW_PX = 8.0
_LK_WINDOW = (15, 15)
_LK_LEVELS = 4


@dataclass(frozen=True)
class CalibrationResidual:
    """What a calibration left between the rectified views.

    Attributes
    ----------
    row_offset_px : float
        Pixels by which the second view's rows lie below the first's at the frame's centre.
    rotation_deg : float
        In-plane rotation of the second view about the frame's centre, degrees (positive:
        the right side lower, in image coordinates with y down).
    points : int
        Matches the fit rests on (0 where it was not measured).
    frames : int
        Pairs it was measured on: 1 for one pair's measurement, more for a pooled one
        (:class:`ResidualPool`), 0 where it was not measured.
    """

    row_offset_px: float = 0.0
    rotation_deg: float = 0.0
    points: int = 0
    frames: int = 0

    def largest_shift_px(self, frame_size: tuple[int, int]) -> float:
        """The farthest any pixel of a ``(width, height)`` frame is moved by the residual."""
        w, h = frame_size
        a = math.radians(abs(self.rotation_deg))
        return abs(self.row_offset_px) + a * math.hypot(w / 2, h / 2)

    def worth_undoing(self, frame_size: tuple[int, int]) -> bool:
        """Measured on enough matches, and moving some pixel of the frame ``MIN_SHIFT_PX`` or more."""
        return self.points >= MIN_POINTS and self.largest_shift_px(frame_size) >= MIN_SHIFT_PX

    def to_dict(self) -> dict:
        """The fields as a plain dict (JSON)."""
        return {"row_offset_px": self.row_offset_px, "rotation_deg": self.rotation_deg, "points": self.points,
                "frames": self.frames}


class ResidualPool:
    """The residual of one camera, pooled over the frames it has measured since :meth:`reset`.

    A rig has one residual, but one frame's measurement scatters about it (views not taken at
    the same instant, a person moving, what of a lens's distortion no affine map holds): the
    median offset and the median rotation of the newest ``size`` measurements stand for it.
    Frames that measured nothing (``points == 0``) do not count.
    """

    def __init__(self, size: int = POOLED_MEASUREMENTS):
        if size < 1:
            raise ValueError(f"size must be at least 1, got {size}")
        self._kept: deque[CalibrationResidual] = deque(maxlen=size)

    def reset(self) -> None:
        """Forget every measurement (a new camera or sequence)."""
        self._kept.clear()

    def update(self, measured: CalibrationResidual) -> CalibrationResidual:
        """Add one frame's measurement; the pooled residual (``points``, ``frames``: the matches and pairs it pools)."""
        if measured.points:
            self._kept.append(measured)
        return self.residual

    @property
    def residual(self) -> CalibrationResidual:
        """The pooled residual; none (``points == 0``) before a frame has measured one."""
        if not self._kept:
            return CalibrationResidual()
        return CalibrationResidual(float(np.median([m.row_offset_px for m in self._kept])),
                                   float(np.median([m.rotation_deg for m in self._kept])),
                                   sum(m.points for m in self._kept), sum(m.frames for m in self._kept))


def residual_matrix(row_offset_px: float, rotation_deg: float, frame_size: tuple[int, int],
                    origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """The 2x3 affine map, in the image's pixels, of a rotation about the full frame's centre and a row offset.

    A point at ``p`` of the ideal second view appears at ``R (p - c) + c + (0, row_offset)``
    of the full frame (``c`` its centre, ``frame_size`` its ``(width, height)``); in an image
    whose top-left is ``origin`` of the frame the same map is taken there.
    """
    a = math.radians(rotation_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    c = np.array([(frame_size[0] - 1) / 2, (frame_size[1] - 1) / 2])
    o = np.asarray(origin, float)
    shift = rot @ (o - c) + c + np.array([0.0, row_offset_px]) - o
    return np.hstack([rot, shift[:, None]])


def _as_rows(image: np.ndarray, orientation: str) -> np.ndarray:
    """The image turned so that its epipolar lines are rows (as the matcher turns a vertical rig)."""
    return cv2.rotate(image, cv2.ROTATE_90_COUNTERCLOCKWISE) if orientation == "vertical" else image


def _check_orientation(orientation: str) -> None:
    if orientation not in _ORIENTATIONS:
        raise ValueError(f"orientation must be one of {_ORIENTATIONS}, not {orientation!r}")


def estimate_residual(left: np.ndarray, right: np.ndarray, max_disparity: int,
                      orientation: str = "horizontal", max_points: int = 120) -> CalibrationResidual:
    """Measure the row offset and rotation between the views of a rectified pair.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3) uint8
        The rectified pair (first and second view).
    max_disparity : int
        Largest disparity a point may have (the matcher's search range): matches beyond it
        are mismatches.
    orientation : {"horizontal", "vertical"}
        Second camera to the right, or below (its residual is then a column offset).
    max_points : int
        Corners tracked (Shi-Tomasi, :func:`cv2.goodFeaturesToTrack`).

    Returns
    -------
    CalibrationResidual
        ``points == 0`` where too few matches survive the checks or they leave the offset
        uncertain (a blank, dim or repetitive view): nothing is measured then.
    """
    if np.shape(left) != np.shape(right):
        raise ValueError(f"left {np.shape(left)} and right {np.shape(right)} images differ in shape")
    _check_orientation(orientation)
    first, second = (_as_rows(_to_gray(np.asarray(v)), orientation) for v in (left, right))
    corners = cv2.goodFeaturesToTrack(first, maxCorners=max_points, qualityLevel=0.01, minDistance=10, blockSize=5)
    if corners is None or len(corners) < MIN_POINTS:
        return CalibrationResidual()
    # Five pyramid levels reach the disparities of everything but the nearest surfaces, whose
    # matches the fit does not need.
    lk = {"winSize": _LK_WINDOW, "maxLevel": _LK_LEVELS}
    found, status, _ = cv2.calcOpticalFlowPyrLK(first, second, corners, None, **lk)
    p0, p1 = corners[:, 0], found[:, 0]
    dx, dy = p1[:, 0] - p0[:, 0], p1[:, 1] - p0[:, 1]
    # Mismatches (a backwards track would double the cost) are left to the robust fit below.
    keep = ((status[:, 0] == 1) & (dx <= _MARGIN_PX) & (dx >= -max_disparity - _MARGIN_PX) & (np.abs(dy) < _MAX_ROW_PX))
    if keep.sum() < MIN_POINTS:
        return CalibrationResidual()
    width = first.shape[1]
    # The rotation's vertical displacement grows with the column in the second view.
    x = p1[keep, 0] - (width - 1) / 2
    y = dy[keep]
    # A slope needs points across the frame; with them all in a strip, the offset alone.
    design = np.c_[np.ones_like(x), x] if np.std(x) >= width / 8 else np.ones((len(x), 1))
    inliers = np.ones(len(y), bool)
    for _ in range(4):  # refit on the points within three robust spreads of the fit
        coef = np.linalg.lstsq(design[inliers], y[inliers], rcond=None)[0]
        r = y - design @ coef
        spread = 1.4826 * float(np.median(np.abs(r[inliers]))) + 0.02
        inliers = np.abs(r) < 3 * spread
        if inliers.sum() < MIN_POINTS:
            return CalibrationResidual()
    # Least squares' standard errors of the offset and the slope, from the inliers' spread.
    errors = spread * np.sqrt(np.diag(np.linalg.inv(design[inliers].T @ design[inliers])))
    if errors[0] > MAX_STANDARD_ERROR_PX:
        return CalibrationResidual()
    # What the fit cannot tell from none (within SIGNIFICANCE standard errors) is taken as none.
    kept = [float(c) if abs(c) >= SIGNIFICANCE * e else 0.0 for c, e in zip(coef, errors)]
    offset, slope = kept[0], (kept[1] if len(kept) > 1 else 0.0)
    return CalibrationResidual(offset, math.degrees(math.atan(slope)), int(inliers.sum()), 1)


def residual_warp(image: np.ndarray, row_offset_px: float, rotation_deg: float, frame_size: tuple[int, int],
                  origin: tuple[int, int] = (0, 0), undo: bool = False) -> np.ndarray:
    """``image`` moved by the residual (:func:`residual_matrix`), or with it taken back out (``undo``).

    Moved is the second view as a calibration leaves it; the image itself is returned where the
    residual is none. Bilinear, at OpenCV's 1/32-pixel steps (finer than any residual a calibration leaves); the border
    repeats the edge pixels.
    """
    if row_offset_px == 0 and rotation_deg == 0:
        return image
    m = residual_matrix(row_offset_px, rotation_deg, frame_size, origin)
    # Undoing takes dst(p) = src(M p): the ideal view's point p is where the residual moved it to.
    flags = cv2.INTER_LINEAR | (cv2.WARP_INVERSE_MAP if undo else 0)
    return cv2.warpAffine(image, m, (image.shape[1], image.shape[0]), flags=flags, borderMode=cv2.BORDER_REPLICATE)


def undo_residual(right: np.ndarray, residual: CalibrationResidual, orientation: str = "horizontal") -> np.ndarray:
    """The second view with ``residual`` taken out (:func:`residual_warp`); the image itself where there is none."""
    _check_orientation(orientation)
    if residual.row_offset_px == 0 and residual.rotation_deg == 0:
        return right
    turned = _as_rows(np.asarray(right), orientation)
    h, w = turned.shape[:2]
    out = residual_warp(turned, residual.row_offset_px, residual.rotation_deg, (w, h), undo=True)
    return cv2.rotate(out, cv2.ROTATE_90_CLOCKWISE) if orientation == "vertical" else out
