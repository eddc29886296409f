"""Dense disparity, matching confidence and depth from a rectified stereo pair (robot side).

The matcher is OpenCV's semi-global matching (:class:`cv2.StereoSGBM`, default,
5-path "3-way" mode) or block matching (:class:`cv2.StereoBM`). Everything
around the OpenCV call is vectorised so that it costs a small fraction of the
match itself: the estimator front end has to run at 60 fps on a 320x240 pair on
one core.

Conventions (see :mod:`stereohead.rig`):

* ``horizontal`` rig: the second image is to the right, ``x_right = x_left - d``;
* ``vertical`` rig: the second camera is below the reference camera,
  ``y_second = y_reference - d``. Both images are turned 90 deg counter-clockwise,
  which maps that geometry onto the horizontal one, and the disparity is turned
  back.

Disparity is returned in the reference (left) image, float32 pixels, NaN where
there is none. This module never looks at ground truth; :func:`bad_pixel_rate`
is the one scoring helper, for benchmarks and tests.

The confidence follows the idea of Jun, Park and Lee (paper 2 of the seeds): a
disparity is trusted where the block it was matched with has texture. The
uniqueness test, the other half of such a confidence, is SGBM's own
``uniquenessRatio``, applied as a hard filter.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import cv2
import numpy as np

from stereohead.frontend.stereo_settings import (
    FACE_AHEAD_OF_PIVOT_M,
    NEAREST_DEPTH_M,
    REFINE_METHODS,
    SGBM_MODES,
    StereoSettings,
    nearest_depth,
    search_range,
)
from stereohead.rig import StereoRig

__all__ = [
    "FACE_AHEAD_OF_PIVOT_M",
    "REFINE_METHODS",
    "NEAREST_DEPTH_M",
    "nearest_depth",
    "blank_regions",
    "StereoSettings",
    "DisparityMap",
    "search_range",
    "compute_disparity",
    "window_disparity",
    "matching_confidence",
    "constrained_disparity",
    "morphological_feature",
    "depth_from_disparity",
    "bad_pixel_rate",
]

_ORIENTATIONS = ("horizontal", "vertical")
_MATCHER_CACHE_SIZE = 8
# Two-size matching: disparities this close below the full-size part's end count as near, so that
# a surface at the split is not left to the full-size match's clipped top end.
_SPLIT_GUARD_PX = 2.0
#: Sizes (1 / scale) a window of the pair may be matched at: pyramid levels of cv2.pyrDown.
_WINDOW_SCALES = (1, 2, 4)


@dataclass(frozen=True)
class DisparityMap:
    """Disparity in the reference image with a per-pixel confidence.

    Attributes
    ----------
    disparity : (H, W) float32
        Pixels; NaN where there is no disparity.
    confidence : (H, W) float32
        In [0, 1]; 0 where ``disparity`` is NaN.
    """

    disparity: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        if not (isinstance(self.disparity, np.ndarray) and isinstance(self.confidence, np.ndarray)):
            raise ValueError("disparity and confidence must be numpy arrays")
        if self.disparity.ndim != 2 or self.disparity.shape != self.confidence.shape:
            raise ValueError(f"disparity {self.disparity.shape} and confidence {self.confidence.shape} "
                             "must be 2-D arrays of one shape")

    @property
    def valid(self) -> np.ndarray:
        """Boolean map of pixels that have a disparity."""
        return ~np.isnan(self.disparity)


# Matcher objects are costly to build and hold no per-image state that changes results,
# so they are cached; the key holds every parameter they are built from.
_matcher_cache: OrderedDict[tuple, cv2.StereoMatcher] = OrderedDict()


def _matcher(settings: StereoSettings, shape: tuple[int, ...]) -> cv2.StereoMatcher:
    p1, p2 = settings.penalties()
    nd = settings.num_disparities
    if settings.lr_tolerance is not None:
        lr = settings.lr_tolerance
    else:
        lr = -1 if settings.method == "bm" else nd  # SGBM cannot switch the check off; see StereoSettings
    key = (settings.method, nd, settings.block_size, settings.sgbm_mode, p1, p2, settings.uniqueness,
           settings.speckle_window, settings.speckle_range, lr, shape)
    matcher = _matcher_cache.get(key)
    if matcher is not None:
        _matcher_cache.move_to_end(key)
        return matcher
    if settings.method == "sgbm":
        matcher = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=nd, blockSize=settings.block_size, P1=p1, P2=p2,
            disp12MaxDiff=lr, uniquenessRatio=settings.uniqueness,
            speckleWindowSize=settings.speckle_window, speckleRange=settings.speckle_range,
            mode=SGBM_MODES[settings.sgbm_mode],
        )
    else:
        matcher = cv2.StereoBM_create(numDisparities=nd, blockSize=settings.block_size)
        matcher.setUniquenessRatio(settings.uniqueness)
        matcher.setSpeckleWindowSize(settings.speckle_window)
        matcher.setSpeckleRange(settings.speckle_range)
        matcher.setDisp12MaxDiff(lr)
    _matcher_cache[key] = matcher
    if len(_matcher_cache) > _MATCHER_CACHE_SIZE:
        _matcher_cache.popitem(last=False)
    return matcher


def _check_pair(left: np.ndarray, right: np.ndarray) -> None:
    for name, image in (("left", left), ("right", right)):
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
            raise ValueError(f"{name} image must be a uint8 numpy array, got "
                             f"{getattr(image, 'dtype', type(image).__name__)}")
        if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise ValueError(f"{name} image must be (H, W) gray or (H, W, 3) RGB, got shape {image.shape}")
    if left.shape != right.shape:
        raise ValueError(f"left {left.shape} and right {right.shape} images differ in shape")


def _to_gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _fill_from_farther_neighbour(disparity: np.ndarray) -> np.ndarray:
    """Fill NaN runs along each row with the smaller disparity of the two valid ends of the run."""
    rows, cols = disparity.shape
    valid = ~np.isnan(disparity)
    column = np.arange(cols)
    # Index of the nearest valid pixel to the left / right of each pixel (-1 / cols: none).
    left_index = np.maximum.accumulate(np.where(valid, column, -1), axis=1)
    right_index = np.minimum.accumulate(np.where(valid, column, cols)[:, ::-1], axis=1)[:, ::-1]
    # A +inf column at each end stands in for "no neighbour" so fmin picks the other side.
    padded = np.full((rows, cols + 2), np.inf, dtype=np.float32)
    padded[:, 1:-1] = np.where(valid, disparity, np.inf)
    from_left = np.take_along_axis(padded, left_index + 1, axis=1)
    from_right = np.take_along_axis(padded, right_index + 1, axis=1)
    filled = np.fmin(from_left, from_right)
    filled[np.isinf(filled)] = np.nan  # rows without a single valid pixel stay empty
    return np.where(valid, disparity, filled).astype(np.float32, copy=False)


def compute_disparity(
    left: np.ndarray,
    right: np.ndarray,
    max_disparity: int | None = None,
    *,
    settings: StereoSettings | None = None,
    orientation: str = "horizontal",
    **overrides,
) -> DisparityMap:
    """Disparity and confidence of a rectified pair, in the reference (left) image.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3) uint8
        Rectified reference and second image (gray or RGB), one shape. RGB is
        converted to gray unless ``use_colour``.
    max_disparity : int, optional
        Search range ``[0, max_disparity)``; default: ``settings.max_disparity``
        (64 for the default settings).
    settings : StereoSettings, optional
        Matcher settings; default ``StereoSettings()``.
    orientation : {"horizontal", "vertical"}
        Rig orientation: second camera to the right (``x_right = x_left - d``) or
        below (``y_second = y_reference - d``).
    **overrides
        StereoSettings fields that replace those of ``settings``.

    Returns
    -------
    DisparityMap
        float32 disparity in pixels (OpenCV's 1/16 px steps), NaN where OpenCV found
        none (left-right check, uniqueness, speckle filter) and, unless
        ``match_border``, in the band of ``num_disparities`` pixels along the left
        border (top border for a vertical rig), where the full search range does not
        fit; confidence from
        :func:`matching_confidence`. With ``settings.full_size_range`` splitting the
        range, disparities beyond its full-size part come from a match at half size, in
        steps of 1/8 px.
    """
    base = StereoSettings() if settings is None else settings
    if not isinstance(base, StereoSettings):
        raise ValueError(f"settings must be a StereoSettings, not {type(base).__name__}")
    if max_disparity is not None:
        overrides["max_disparity"] = max_disparity
    if overrides:
        merged = base.to_dict()
        unknown = sorted(set(overrides) - set(merged))
        if unknown:
            raise ValueError(f"unknown StereoSettings overrides: {unknown}")
        merged.update(overrides)
        base = StereoSettings(**merged)
    settings = base
    if orientation not in _ORIENTATIONS:
        raise ValueError(f"orientation must be one of {_ORIENTATIONS}, not {orientation!r}")
    _check_pair(left, right)

    if settings.use_colour and left.ndim != 3:
        raise ValueError(f"use_colour=True needs (H, W, 3) RGB images, got shape {left.shape}")
    gray_left = _to_gray(left)
    if settings.use_colour:
        pair = (left, right)
    else:
        pair = (gray_left, _to_gray(right))
    if orientation == "vertical":
        pair = tuple(cv2.rotate(image, cv2.ROTATE_90_COUNTERCLOCKWISE) for image in pair)
    nd = settings.num_disparities
    rows, cols = pair[0].shape[:2]
    if cols <= nd and not settings.match_border:  # border matching widens the pair by the search range
        along = "height" if orientation == "vertical" else "width"
        raise ValueError(f"image {along} {cols} px must exceed the search range num_disparities={nd}")
    if min(rows, cols) < settings.block_size:
        raise ValueError(f"image {rows}x{cols} is smaller than block_size={settings.block_size}")

    if settings.full_size_disparities < nd:
        disparity = _match_two_sizes(pair, settings)
    else:
        disparity = _match(pair, settings)
    # Fill along the epipolar lines, i.e. before a vertical rig's disparity is turned back.
    dense = _fill_from_farther_neighbour(disparity) if settings.fill_invalid else disparity
    if orientation == "vertical":
        disparity = cv2.rotate(disparity, cv2.ROTATE_90_CLOCKWISE)
        dense = cv2.rotate(dense, cv2.ROTATE_90_CLOCKWISE) if settings.fill_invalid else disparity
    # Confidence of the matches alone: filled pixels get 0.
    confidence = matching_confidence(gray_left, disparity, settings)
    return DisparityMap(dense, confidence)


def _match(pair: tuple[np.ndarray, np.ndarray], settings: StereoSettings) -> np.ndarray:
    """Float32 disparity (NaN: none) of a pair turned so that its epipolar lines are rows."""
    nd = settings.num_disparities
    blank = [blank_regions(image, settings.block_size) for image in pair]
    if settings.match_border:
        # Widen by the band OpenCV cannot match, then cut it off again: the image's own left
        # columns now have the full search range in front of them.
        pair = tuple(cv2.copyMakeBorder(image, 0, 0, nd, 0, cv2.BORDER_REPLICATE) for image in pair)
    raw = _matcher(settings, pair[0].shape).compute(*pair)
    if settings.match_border:
        raw = raw[:, nd:]
        # A match inside the copied columns (x - d < 0) is no match: the second camera does not
        # see that point. Uniqueness rejects most; this rejects the rest.
        raw[raw > 16 * np.arange(raw.shape[1], dtype=np.int32)] = -16
    disparity = raw.astype(np.float32)
    disparity *= 1.0 / 16.0
    # cv2 marks "no disparity" with minDisparity - 1, i.e. -1 px (raw -16).
    disparity[raw < 0] = np.nan
    if not settings.match_border:
        # OpenCV 4.x already leaves this band invalid in every mode; the contract should not hang on that.
        disparity[:, :nd] = np.nan
    _drop_blank_matches(disparity, *blank)
    return disparity


def _match_two_sizes(pair: tuple[np.ndarray, np.ndarray], settings: StereoSettings) -> np.ndarray:
    """:func:`_match` of the full-size part of the range at full size, of the whole range at half size.

    Where the half-size match finds a surface nearer than the full-size part reaches, its
    disparity (doubled, each pixel taken to the 2x2 full-size pixels it covers) stands;
    elsewhere the full-size match does. A full-size match at the top of its range that the
    half-size match does not confirm is what a nearer surface leaves when its true disparity
    lies beyond the range, and is dropped.
    """
    split = settings.full_size_disparities
    full = _match(pair, _single_size(settings, split, 1))
    half_pair = tuple(cv2.pyrDown(image) for image in pair)
    half = _match(half_pair, _single_size(settings, math.ceil(settings.num_disparities / 2), 2))
    half = _to_full_size(half, 2)[:full.shape[0], :full.shape[1]]
    guard = np.float32(_SPLIT_GUARD_PX)
    near = half >= split - guard  # False where the half-size match has none (NaN)
    unconfirmed = (full >= split - guard) & ~(np.abs(full - half) <= 2 * guard)
    full[unconfirmed] = np.nan
    full[near] = half[near]
    return full


def _single_size(settings: StereoSettings, max_disparity: int, scale: int, **fields) -> StereoSettings:
    """``settings`` for one :func:`_match` of ``max_disparity`` disparities on the pair at ``1 / scale`` size.

    A speckle is an area, so its window shrinks with the square of the size; its disparity
    steps shrink with the size.
    """
    return replace(settings, max_disparity=max_disparity, full_size_range=0,
                   speckle_window=settings.speckle_window // (scale * scale),
                   speckle_range=max(1, settings.speckle_range // scale), **fields)


def _to_full_size(disparity: np.ndarray, scale: int) -> np.ndarray:
    """A disparity matched at ``1 / scale`` size, in full-size pixels: each value doubled per level, on its cells."""
    if scale == 1:
        return disparity
    out = cv2.resize(disparity, (disparity.shape[1] * scale, disparity.shape[0] * scale),
                     interpolation=cv2.INTER_NEAREST)
    out *= np.float32(scale)
    return out


def window_disparity(
    left: np.ndarray,
    right: np.ndarray,
    window: tuple[int, int, int, int],
    reach: float,
    *,
    scale: int = 1,
    settings: StereoSettings | None = None,
    orientation: str = "horizontal",
) -> DisparityMap:
    """Disparity of a rectified pair inside ``window`` only, searched over ``[0, reach)`` px.

    What a tracked head needs between full detections: the pixels about the head and
    the disparities up to the nearest it can come. The matcher sees only the window's
    rows and columns, the second image's columns its search reaches, and ``reach``
    disparities (rounded up to a multiple of 16) instead of the full search range. The
    search starts at 0, so that the room behind the head gets its own disparity rather
    than the one in the search nearest to it. A surface nearer than the search reaches is
    mostly matched to its top end, and matches there are dropped; the rest of it gets a
    wrong disparity, as beyond the whole frame's search in :func:`compute_disparity`.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3) uint8
        Rectified pair, as for :func:`compute_disparity`.
    window : (x0, y0, x1, y1)
        Exclusive-end pixel box in the left image; clipped to it.
    reach : float
        Largest disparity searched, full-size pixels.
    scale : {1, 2, 4}
        Match the pair at ``1 / scale`` of its size (:func:`cv2.pyrDown`): a large head
        keeps enough pixels, and the match costs about ``scale**3`` times less. Each
        disparity then stands for the ``scale x scale`` full-size pixels it covers.
    settings : StereoSettings, optional
        Matcher settings (``max_disparity`` and ``full_size_range`` are replaced by the search).
    orientation : {"horizontal", "vertical"}

    Returns
    -------
    DisparityMap
        Of the full image size; NaN disparity and 0 confidence outside the window.
    """
    settings = StereoSettings() if settings is None else settings
    if not isinstance(settings, StereoSettings):
        raise ValueError(f"settings must be a StereoSettings, not {type(settings).__name__}")
    if orientation not in _ORIENTATIONS:
        raise ValueError(f"orientation must be one of {_ORIENTATIONS}, not {orientation!r}")
    if scale not in _WINDOW_SCALES:
        raise ValueError(f"scale must be one of {_WINDOW_SCALES}, not {scale!r}")
    _check_pair(left, right)
    if not (math.isfinite(reach) and reach > 0):
        raise ValueError(f"reach must be a positive number of pixels, not {reach!r}")
    rows, cols = left.shape[:2]
    x0, y0, x1, y1 = (int(v) for v in window)
    clipped = x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cols), min(y1, rows)
    if min(x1 - x0, y1 - y0) < settings.block_size * scale:
        raise ValueError(f"window {x0},{y0},{x1},{y1} holds less than a {settings.block_size} px matching "
                         f"block at 1/{scale} size")
    pair = (left, right)
    if orientation == "vertical":  # epipolar lines become rows, as in compute_disparity
        pair = tuple(cv2.rotate(image, cv2.ROTATE_90_COUNTERCLOCKWISE) for image in pair)
        x0, y0, x1, y1 = y0, cols - x1, y1, cols - x0
    shape = pair[0].shape[:2]
    count = 16 * math.ceil(math.ceil(reach / scale) / 16)
    # The window's rows (whole pyramid cells), at the matching size; only they are made gray.
    sy0, sy1 = y0 // scale, -(-y1 // scale)
    strips = [np.ascontiguousarray(image[sy0 * scale: sy1 * scale]) for image in pair]
    if not settings.use_colour:
        strips = [_to_gray(image) for image in strips]
    short = (sy1 - sy0) * scale - strips[0].shape[0]  # the image ends inside the last cell
    if short:
        strips = [cv2.copyMakeBorder(image, 0, short, 0, 0, cv2.BORDER_REPLICATE) for image in strips]
    for _ in range(scale.bit_length() - 1):
        strips = [cv2.pyrDown(image) for image in strips]
    sx0, sx1 = x0 // scale, min(-(-x1 // scale), strips[0].shape[1])
    # Widened on the left so that every window column has the whole search in front of it
    # (copies of the border column where the image ends, as match_border does).
    start = sx0 - count
    if start < 0:
        strips = [cv2.copyMakeBorder(image, 0, 0, -start, 0, cv2.BORDER_REPLICATE) for image in strips]
        sx0, sx1, start = sx0 - start, sx1 - start, 0
    crops = tuple(np.ascontiguousarray(image[:, start: sx1]) for image in strips)
    found = _match(crops, _single_size(settings, count, scale, match_border=False))[:, count:]
    # A match into the copied columns (x - d < 0) sees nothing the second camera saw.
    columns = np.arange(x0 // scale, x0 // scale + found.shape[1], dtype=np.float32)
    found[(found >= count - 1.5) | (found > columns)] = np.nan
    found = _to_full_size(found, scale)
    oy, ox = y0 - sy0 * scale, x0 - (x0 // scale) * scale
    disparity = np.full(shape, np.nan, np.float32)
    disparity[y0:y1, x0:x1] = found[oy: oy + y1 - y0, ox: ox + x1 - x0]
    if orientation == "vertical":
        disparity = cv2.rotate(disparity, cv2.ROTATE_90_CLOCKWISE)
    confidence = np.zeros_like(disparity)
    wx0, wy0, wx1, wy1 = clipped
    gray_window = _to_gray(np.ascontiguousarray(left[wy0:wy1, wx0:wx1]))
    confidence[wy0:wy1, wx0:wx1] = matching_confidence(gray_window, disparity[wy0:wy1, wx0:wx1], settings)
    return DisparityMap(disparity, confidence)


def blank_regions(image: np.ndarray, block_size: int = 5) -> np.ndarray | None:
    """Pixels in or within a matching block of the image's blank (all-zero) regions; None if it has none.

    A rectified pair from converging or distorted cameras has black margins where no
    camera pixel maps: their edge with the image is a strong, false texture that the
    matcher pairs across. Zero pixels count only as regions of at least 5 x 5 (dark
    hair in the dark is not a margin). ``block_size`` 0: the regions, not widened.
    """
    gray = image if image.ndim == 2 else image.max(axis=2)
    zero = cv2.compare(gray, 0, cv2.CMP_EQ)
    if not cv2.countNonZero(zero):
        return None
    zero = cv2.morphologyEx(zero, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    if not cv2.countNonZero(zero):
        return None
    if block_size <= 0:  # the regions themselves
        return zero.astype(bool)
    k = int(block_size) + 2
    return cv2.dilate(zero, np.ones((k, k), np.uint8)).astype(bool)


def _drop_blank_matches(disparity: np.ndarray, left_blank: np.ndarray | None,
                        right_blank: np.ndarray | None) -> None:
    """NaN (in place) where the reference pixel, or the pixel it matched, lies in a blank region."""
    if left_blank is not None:
        disparity[left_blank] = np.nan
    if right_blank is not None:
        rows, cols = disparity.shape
        matched = np.flatnonzero(np.isfinite(disparity))
        y, x = np.divmod(matched, cols)
        xr = np.clip(np.rint(x - disparity.ravel()[matched]).astype(np.int64), 0, cols - 1)
        disparity.ravel()[matched[right_blank[y, xr]]] = np.nan


def matching_confidence(gray: np.ndarray, disparity: np.ndarray, settings: StereoSettings) -> np.ndarray:
    """Texture confidence of each disparity, in [0, 1].

    ``s / (s + settings.texture_sigma)`` with ``s`` the gray-level standard
    deviation over the ``block_size`` window around the pixel (the window that
    was matched); 0 where ``disparity`` is NaN.

    Parameters
    ----------
    gray : (H, W) uint8
        The reference image, gray.
    disparity : (H, W) float
        Disparity in the reference image, NaN where invalid.
    settings : StereoSettings
        Gives ``block_size`` and ``texture_sigma``.

    Returns
    -------
    (H, W) float32
    """
    if not isinstance(gray, np.ndarray) or gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError(f"gray must be an (H, W) uint8 array, got "
                         f"{getattr(gray, 'shape', None)} {getattr(gray, 'dtype', type(gray).__name__)}")
    if disparity.shape != gray.shape:
        raise ValueError(f"disparity {disparity.shape} and gray {gray.shape} differ in shape")
    window = (settings.block_size, settings.block_size)
    mean = cv2.boxFilter(gray, cv2.CV_32F, window, borderType=cv2.BORDER_REFLECT)
    std = cv2.sqrBoxFilter(gray, cv2.CV_32F, window, borderType=cv2.BORDER_REFLECT)
    # In place, without temporaries: right after the match the caches are cold and every fresh
    # 320x240 float array costs as much as the arithmetic on it.
    # std <- sqrt(max(E[g^2] - E[g]^2, 0)); float32 rounding can dip below 0 on flat patches.
    np.multiply(mean, mean, out=mean)
    std -= mean
    np.maximum(std, 0.0, out=std)
    np.sqrt(std, out=std)
    np.add(std, np.float32(settings.texture_sigma), out=mean)
    confidence = np.divide(std, mean, out=std)
    # A multiply, not a masked assignment: invalid pixels are scattered and masked writes
    # cost several times more.
    confidence *= ~np.isnan(disparity)
    return confidence


def _check_threshold(threshold: float) -> None:
    if not (0.0 <= threshold <= 1.0):
        raise ValueError(f"confidence threshold must lie in [0, 1], not {threshold!r}")


def constrained_disparity(dmap: DisparityMap, threshold: float = 0.5) -> np.ndarray:
    """Disparity where the confidence exceeds ``threshold``, NaN elsewhere (float32, a copy)."""
    _check_threshold(threshold)
    out = dmap.disparity.astype(np.float32, copy=True)
    out[~(dmap.confidence > threshold)] = np.nan
    return out


def morphological_feature(dmap: DisparityMap, threshold: float = 0.5) -> np.ndarray:
    """Paper 2, eq. (1): True where the disparity is valid and its confidence exceeds ``threshold``."""
    _check_threshold(threshold)
    return (dmap.confidence > threshold) & dmap.valid


def depth_from_disparity(disparity: np.ndarray, rig: StereoRig) -> np.ndarray:
    """Depth in metres (float32) of each disparity via ``rig``; NaN where the disparity is invalid."""
    if not isinstance(rig, StereoRig):
        raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
    # In float32 throughout (the result's precision): a frame's worth in a fifth of the time
    # float64 takes.
    return rig.disparity_to_depth(disparity, dtype=np.float32)


def bad_pixel_rate(disparity: np.ndarray, truth: np.ndarray, evaluate: np.ndarray, threshold: float = 1.0) -> float:
    """Share of evaluated pixels whose disparity is off by more than ``threshold`` px.

    Evaluated are the pixels where ``evaluate`` is True and ``truth > 0`` (0 and NaN
    mean unknown). A pixel without disparity (NaN) counts as bad, as in Middlebury's
    "bad-1" score.
    """
    disparity = np.asarray(disparity, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    evaluate = np.asarray(evaluate)
    if evaluate.dtype != bool:
        raise ValueError(f"evaluate must be a boolean mask, not {evaluate.dtype}")
    if not (disparity.shape == truth.shape == evaluate.shape):
        raise ValueError(f"disparity {disparity.shape}, truth {truth.shape} and evaluate {evaluate.shape} "
                         "must have one shape")
    if not threshold > 0:
        raise ValueError(f"threshold must be positive, not {threshold!r}")
    counted = evaluate & (truth > 0)
    if not counted.any():
        raise ValueError("no pixel to evaluate: evaluate & (truth > 0) is empty")
    good = np.abs(disparity[counted] - truth[counted]) <= threshold  # NaN compares False: bad
    return float(1.0 - good.mean())
