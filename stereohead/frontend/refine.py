"""Sub-pixel refinement of the head's disparity (robot side).

SGBM's sub-pixel disparity is a parabola through three matching costs. On the
renders it is pulled towards whole pixels ("pixel locking": up to 0.2 px off at
fractional disparities near 0.4-0.6, against 0.05 px near whole ones) and its
window assumes a surface parallel to the image, which a face is not. At 2 m and
640x480 a tenth of a pixel is 8 mm of depth, a large share of the 70 mm a head
spans. Only the head's pattern box (:func:`stereohead.frontend.pattern.pattern_box`, plus
a margin) is refined: that is where the pattern reads depth, and it keeps the
cost to a few milliseconds at 640x480. Two methods (``StereoSettings.refine_method``):

``plane`` (the default)
    :data:`PLANE_ITERATIONS` Gauss-Newton iterations of the matching error. Each
    resamples the second image (bicubic) at every pixel's current disparity, so
    the window follows the slant of the face, and estimates the window's
    remaining shift from the mean-free residual projected on the resampled
    gradient. A pixel's new disparity is the least-squares plane of the current
    disparities over its window (weighted like the shift, by the squared
    gradient), evaluated at the pixel, minus that shift. Taking the plane rather
    than the pixel's own value is what lets the iteration converge: the shift is
    a window mean, and adding it to each pixel's own value lets every pixel's
    noise pile up from one iteration to the next (a second plain step made the
    error larger). Only pixels within :data:`HEAD_BAND` of the head's median
    disparity take part, so that windows at the head's outline do not average in
    the background. Each pixel stays within :data:`MAX_STEP_PX` of SGBM's value.
``step``
    One Gauss-Newton step per pixel from SGBM's value, bilinear resampling, every
    valid pixel in the windows (the earlier default; models and pattern datasets
    recorded without a ``refine_method`` were made with it).

See docs/benchmarks.md, "Depth quality", for what each gives on renders.
"""

from __future__ import annotations

import cv2
import numpy as np

from stereohead.frontend.pattern import pattern_box
from stereohead.frontend.stereo import REFINE_METHODS, StereoSettings

__all__ = ["refine_disparity", "REFINE_METHODS", "MAX_STEP_PX", "PLANE_ITERATIONS", "HEAD_BAND"]

#: Largest change from SGBM's disparity (px): beyond it the linearisation does not hold.
MAX_STEP_PX = 0.5
#: Iterations of the ``plane`` method: 2 and 3 scored alike on renders, 1 is the plain step's error.
PLANE_ITERATIONS = 2
#: ``plane``: pixels whose disparity differs from the head's median by more than this share of
#: it (about 0.3 m of depth at 2 m) are background or occluders and stay out of the windows.
HEAD_BAND = 0.15
# Columns beyond those a resampling reads that the second image's crop keeps (cubic taps, Sobel).
_RESAMPLE_SLACK_PX = 4


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _region(box: np.ndarray, shape: tuple[int, int], margin: int) -> tuple[int, int, int, int]:
    """The pattern box of ``box`` grown by ``margin`` pixels, clipped to the image."""
    h, w = shape
    x0, y0, x1, y1 = pattern_box(box)
    x0, y0 = max(int(np.floor(x0)) - margin, 0), max(int(np.floor(y0)) - margin, 0)
    x1, y1 = min(int(np.ceil(x1)) + margin, w), min(int(np.ceil(y1)) + margin, h)
    return x0, y0, x1, y1


def _refine_step_horizontal(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray,
                            window: int) -> np.ndarray:
    x0, y0, x1, y1 = _region(box, disparity.shape, window)  # the windows of the box's border pixels reach this far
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


def _plane_at_centre(values: np.ndarray, weights: np.ndarray, total: np.ndarray, u: np.ndarray, v: np.ndarray,
                     size: tuple[int, int]) -> np.ndarray:
    """Each pixel's weighted least-squares plane of ``values`` over its ``size`` window, at the pixel.

    ``total`` is the window sum of ``weights``; ``u``, ``v`` the pixel coordinates, centred
    on the region (float32 keeps the moments exact enough there). Where the window's
    weighted points do not span a plane (a line, a point, no weight), the weighted mean.
    """
    def window_mean(a):
        return _window_sum(a, size) / safe

    safe = np.where(total > 0, total, 1.0)
    wu, wv = weights * u, weights * v
    mu, mv, mean = window_mean(wu), window_mean(wv), window_mean(weights * values)
    cuu = window_mean(wu * u) - mu * mu
    cuv = window_mean(wu * v) - mu * mv
    cvv = window_mean(wv * v) - mv * mv
    cud = window_mean(wu * values) - mu * mean
    cvd = window_mean(wv * values) - mv * mean
    det = cuu * cvv - cuv * cuv
    spans = det > 1e-4 * np.maximum(cuu * cvv, 1e-12)
    det = np.where(spans, det, 1.0)
    slope_u = np.where(spans, (cvv * cud - cuv * cvd) / det, 0.0)
    slope_v = np.where(spans, (cuu * cvd - cuv * cud) / det, 0.0)
    return mean + slope_u * (u - mu) + slope_v * (v - mv)


def _window_sum(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Sum over each pixel's window; outside the region counts as nothing."""
    return cv2.boxFilter(a, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)


def _refine_plane_horizontal(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray,
                             window: int) -> np.ndarray:
    # Two iterations of window-wide sums reach one window beyond the box: the pixels there feed
    # the box's results. Their own results come from truncated windows; the pattern reads none.
    x0, y0, x1, y1 = _region(box, disparity.shape, window + 1)
    out = disparity.astype(np.float32, copy=True)
    if x1 <= x0 or y1 <= y0:
        return out
    d = out[y0:y1, x0:x1]
    finite = np.isfinite(d)
    bx0, by0, bx1, by1 = (int(round(float(c))) for c in box)
    qw, qh = max((bx1 - bx0) // 4, 0), max((by1 - by0) // 4, 0)
    middle = disparity[max(by0 + qh, 0):max(by1 - qh, 0), max(bx0 + qw, 0):max(bx1 - qw, 0)]
    middle = middle[np.isfinite(middle)]
    if middle.size == 0:
        return out
    head_disparity = float(np.median(middle))
    head = finite & (np.abs(np.where(finite, d, 0.0) - head_disparity) <= HEAD_BAND * head_disparity)
    if not head.any():
        return out
    start = np.where(head, d, 0.0).astype(np.float32)
    weight = head.astype(np.float32)
    # Only the second image's columns the region's disparities reach are resampled (bicubic reads
    # two pixels either side, the gradient one more): the same values for less of the strip.
    c0 = max(int(np.floor(x0 - float(start[head].max()) - MAX_STEP_PX)) - _RESAMPLE_SLACK_PX, 0)
    c1 = min(int(np.ceil(x1 - float(start[head].min()) + MAX_STEP_PX)) + _RESAMPLE_SLACK_PX, right.shape[1])
    xs, ys = np.meshgrid(np.arange(x0, x1, dtype=np.float32), np.arange(y0, y1, dtype=np.float32))
    u, v = xs - np.float32((x0 + x1) / 2), ys - np.float32((y0 + y1) / 2)
    xs -= np.float32(c0)
    r = right[:, c0:c1].astype(np.float32)
    r_grad = cv2.Sobel(r, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
    reference = left[y0:y1, x0:x1].astype(np.float32)
    size = (window, window)
    current = start
    for _ in range(PLANE_ITERATIONS):
        map_x = xs - current
        # Bicubic: bilinear resampling low-passes the image by an amount that depends on the
        # fractional shift, a pull towards whole pixels of its own.
        warped = cv2.remap(r, map_x, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        grad = cv2.remap(r_grad, map_x, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE) * weight
        residual = (reference - warped) * weight
        residual -= cv2.boxFilter(residual, -1, size)  # the two cameras' exposure and shading differ a little
        g2 = grad * grad
        g2_sum = _window_sum(g2, size)
        # R(x - d - s) ~ R(x - d) - s G = L  =>  s = -sum(e G) / sum(G^2) with e = L - R(x - d).
        shift = np.clip(_window_sum(residual * grad, size) / np.maximum(g2_sum, 1e-3), -MAX_STEP_PX, MAX_STEP_PX)
        plane = _plane_at_centre(current, g2, g2_sum, u, v, size)
        moved = np.clip(plane - shift, start - MAX_STEP_PX, start + MAX_STEP_PX)
        current = np.where(head & (g2_sum > 1e-3), moved, start).astype(np.float32)
    out[y0:y1, x0:x1] = np.where(head, current, d)
    return out


def refine_disparity(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray,
                     settings: StereoSettings, orientation: str = "horizontal") -> np.ndarray:
    """The disparity with sub-pixel refinement inside the head's pattern box.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3) uint8
        The rectified pair the disparity was matched on.
    disparity : (H, W) float
        From :func:`stereohead.frontend.stereo.compute_disparity` (pixels, NaN invalid).
    box : (4,) array
        Head box ``x0, y0, x1, y1`` (exclusive end) in reference-image pixels.
    settings : StereoSettings
        ``refine_window`` (odd, pixels) sets the window, 0 returns a copy unchanged;
        ``refine_method`` is one of :data:`REFINE_METHODS`.
    orientation : {"horizontal", "vertical"}
        As for :func:`~stereohead.frontend.stereo.compute_disparity`.

    Returns
    -------
    (H, W) float32
        A copy; only valid pixels in and around the box change, by at most
        :data:`MAX_STEP_PX` from ``disparity``; NaN stays NaN.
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
    refine = _refine_plane_horizontal if settings.refine_method == "plane" else _refine_step_horizontal
    left, right, box = np.asarray(left), np.asarray(right), np.asarray(box, dtype=np.float64)
    if orientation == "horizontal":
        return _refine_strip(left, right, disparity, box, window, refine)
    # As compute_disparity does: turn the pair 90 deg counter-clockwise, which maps the
    # vertical geometry onto the horizontal one; (x, y) goes to (y, W - 1 - x).
    w = disparity.shape[1]
    turn = cv2.ROTATE_90_COUNTERCLOCKWISE
    turned_box = np.array([box[1], w - box[2], box[3], w - box[0]])
    out = _refine_strip(cv2.rotate(left, turn), cv2.rotate(right, turn), cv2.rotate(disparity.astype(np.float32), turn),
                        turned_box, window, refine)
    return cv2.rotate(out, cv2.ROTATE_90_CLOCKWISE)


def _refine_strip(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, box: np.ndarray, window: int,
                  refine) -> np.ndarray:
    """``refine`` on the rows it reads (both methods' regions lie inside the plane's).

    So the gray conversion and the gradients cost a strip of the frame, not all of it.
    """
    _, y0, _, y1 = _region(box, disparity.shape, window + 1)
    out = disparity.astype(np.float32, copy=True)
    if y1 > y0:
        rows = slice(y0, y1)
        out[rows] = refine(_gray(left[rows]), _gray(right[rows]), out[rows], box - np.array([0.0, y0, 0.0, y0]),
                           window)
    return out
