"""Sub-pixel refinement of the head's disparity (robot side).

SGBM's sub-pixel disparity is a parabola through three matching costs. On the
renders it is pulled towards whole pixels ("pixel locking": up to 0.2 px off at
fractional disparities near 0.4-0.6, against 0.05 px near whole ones) and its
window assumes a surface parallel to the image, which a face is not. At 2 m and
640x480 a tenth of a pixel is 8 mm of depth, a large share of the 70 mm a head
spans.

:func:`refine_disparity` takes one Gauss-Newton step of the matching error per
pixel: the second image is resampled at each pixel's own disparity (so the window
follows the slant of the face), the mean-free residual against the reference
image is projected on the resampled gradient over a ``window`` x ``window``
neighbourhood, and the disparity moves by the result, at most half a pixel. Only
the head's pattern box (:func:`stereohead.patterns.pattern_box`, plus a margin) is
refined: that is where the pattern reads depth, and it keeps the cost to a few
milliseconds at 640x480.
"""

from __future__ import annotations

import cv2
import numpy as np

from .patterns.extract import pattern_box
from .stereo import StereoSettings

__all__ = ["refine_disparity"]

#: Largest change of one refinement step (px): beyond it the linearisation does not hold.
MAX_STEP_PX = 0.5


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _refine_horizontal(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray,
                       window: int) -> np.ndarray:
    h, w = disparity.shape
    x0, y0, x1, y1 = pattern_box(box)
    margin = window  # the windows of the box's border pixels reach this far
    x0, y0 = max(int(np.floor(x0)) - margin, 0), max(int(np.floor(y0)) - margin, 0)
    x1, y1 = min(int(np.ceil(x1)) + margin, w), min(int(np.ceil(y1)) + margin, h)
    out = disparity.astype(np.float32, copy=True)
    if x1 <= x0 or y1 <= y0:
        return out
    d = out[y0:y1, x0:x1]
    valid = np.isfinite(d)
    if not valid.any():
        return out
    weight = valid.astype(np.float32)
    dd = np.where(valid, d, 0.0).astype(np.float32)
    xs, ys = np.meshgrid(np.arange(x0, x1, dtype=np.float32), np.arange(y0, y1, dtype=np.float32))
    r = right.astype(np.float32)
    # x_right = x_left - d: sample the second image there, with its x-gradient.
    map_x = xs - dd
    warped = cv2.remap(r, map_x, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    grad = cv2.remap(cv2.Sobel(r, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8), map_x, ys, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE) * weight
    size = (window, window)
    residual = (left[y0:y1, x0:x1].astype(np.float32) - warped) * weight
    # Mean-free over the window: the two cameras' exposure and shading differ a little.
    residual -= cv2.boxFilter(residual, -1, size)
    num = cv2.boxFilter(residual * grad, -1, size, normalize=False)
    den = cv2.boxFilter(grad * grad, -1, size, normalize=False)
    # R(x - d - s) ~ R(x - d) - s G = L  =>  s = -sum(e G) / sum(G^2) with e = L - R(x - d).
    step = np.clip(num / np.maximum(den, 1e-3), -MAX_STEP_PX, MAX_STEP_PX)
    out[y0:y1, x0:x1] = np.where(valid, dd - step, np.nan)
    return out


def refine_disparity(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray,
                     settings: StereoSettings, orientation: str = "horizontal") -> np.ndarray:
    """The disparity with sub-pixel refinement inside the head's pattern box.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3) uint8
        The rectified pair the disparity was matched on.
    disparity : (H, W) float
        From :func:`stereohead.stereo.compute_disparity` (pixels, NaN invalid).
    box : (4,) array
        Head box ``x0, y0, x1, y1`` (exclusive end) in reference-image pixels.
    settings : StereoSettings
        ``refine_window`` (odd, pixels) sets the window; 0 returns a copy unchanged.
    orientation : {"horizontal", "vertical"}
        As for :func:`~stereohead.stereo.compute_disparity`.

    Returns
    -------
    (H, W) float32
        A copy; only valid pixels in and around the box change, by at most
        :data:`MAX_STEP_PX`; NaN stays NaN.
    """
    disparity = np.asarray(disparity)
    if disparity.ndim != 2 or np.shape(left)[:2] != disparity.shape or np.shape(right)[:2] != disparity.shape:
        raise ValueError(f"left {np.shape(left)}, right {np.shape(right)} and disparity {disparity.shape} "
                         "must share one (H, W)")
    if orientation not in ("horizontal", "vertical"):
        raise ValueError(f"orientation must be horizontal or vertical, not {orientation!r}")
    window = settings.refine_window
    if window == 0:
        return disparity.astype(np.float32, copy=True)
    gl, gr = _gray(np.asarray(left)), _gray(np.asarray(right))
    box = np.asarray(box, dtype=np.float64)
    if orientation == "horizontal":
        return _refine_horizontal(gl, gr, disparity, box, window)
    # As compute_disparity does: turn the pair 90 deg counter-clockwise, which maps the
    # vertical geometry onto the horizontal one; (x, y) goes to (y, W - 1 - x).
    w = disparity.shape[1]
    turn = cv2.ROTATE_90_COUNTERCLOCKWISE
    turned_box = np.array([box[1], w - box[2], box[3], w - box[0]])
    out = _refine_horizontal(cv2.rotate(gl, turn), cv2.rotate(gr, turn),
                             cv2.rotate(disparity.astype(np.float32), turn), turned_box, window)
    return cv2.rotate(out, cv2.ROTATE_90_CLOCKWISE)
