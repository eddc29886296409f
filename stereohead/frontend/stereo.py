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
from dataclasses import asdict, dataclass, fields

import cv2
import numpy as np

from stereohead.rig import StereoRig

__all__ = [
    "NEAREST_DEPTH_M",
    "nearest_depth",
    "blank_regions",
    "StereoSettings",
    "DisparityMap",
    "search_range",
    "compute_disparity",
    "matching_confidence",
    "constrained_disparity",
    "morphological_feature",
    "depth_from_disparity",
    "bad_pixel_rate",
]

_METHODS = ("sgbm", "bm")
_SGBM_MODES = {
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}
_ORIENTATIONS = ("horizontal", "vertical")
# OpenCV's limits: StereoBM blocks are 5..255 px, SGBM's 1..255 px (it needs odd sizes too).
_MAX_BLOCK = 255
_BM_MIN_BLOCK = 5
# A search range beyond this is no longer a stereo rig, it is a typo.
_MAX_SEARCH_RANGE = 1024
_MATCHER_CACHE_SIZE = 8
_MAX_REFINE_WINDOW = 31
#: Sub-pixel refinement methods (see :mod:`stereohead.frontend.refine`).
REFINE_METHODS = ("plane", "step")
#: What settings recorded before a field existed (a model's or a pattern dataset's) were made
#: with: the field's value that reproduces them, not today's default.
_BEFORE_RECORDED = {"match_border": False, "refine_window": 0, "refine_method": "step"}
#: Nearest depth (m) the rig-derived search range of :meth:`StereoSettings.for_rig` reaches
#: when no working distance is given: the portrait, robot and studio scenarios put the head
#: 1.4 m or farther from the camera.
NEAREST_DEPTH_M = 1.2
#: The face and hair stand this far in front of the head pivot whose distance a band gives, m.
FACE_AHEAD_OF_PIVOT_M = 0.15


def nearest_depth(distance: tuple[float, float] | None) -> float:
    """Nearest depth (m) the matcher must reach for heads ``distance = (lo, hi)`` m from the camera.

    The face stands :data:`FACE_AHEAD_OF_PIVOT_M` in front of the nearest head; never
    farther than :data:`NEAREST_DEPTH_M` (what the front end searched before bands existed),
    never nearer than 0.2 m. None: :data:`NEAREST_DEPTH_M`.
    """
    if distance is None:
        return NEAREST_DEPTH_M
    lo, hi = (float(d) for d in distance)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"a distance band needs 0 < lo < hi metres, got {lo}:{hi}")
    return max(0.2, min(NEAREST_DEPTH_M, lo - FACE_AHEAD_OF_PIVOT_M))


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _round_up_16(value: int) -> int:
    return 16 * math.ceil(value / 16)


@dataclass(frozen=True)
class StereoSettings:
    """Matcher and post-processing choices for :func:`compute_disparity`.

    Parameters
    ----------
    method : {"sgbm", "bm"}
        ``cv2.StereoSGBM`` (semi-global matching) or ``cv2.StereoBM`` (block matching).
    max_disparity : int
        Disparities ``[0, max_disparity)`` are searched; rounded up to a multiple of 16
        (:attr:`num_disparities`), as OpenCV requires.
    block_size : int
        Odd matching block size in pixels; StereoBM needs at least 5.
    sgbm_mode : {"3way", "sgbm", "hh", "hh4"}
        ``cv2.STEREO_SGBM_MODE_*``: 5 paths (3-way, fastest), 5 paths, 8 paths, 4 paths.
    p1, p2 : int or None
        SGBM smoothness penalties for disparity steps of 1 and of more than 1;
        None means ``8 * channels * block_size**2`` and ``32 * channels * block_size**2``.
        ``p2`` must exceed ``p1``. Ignored by StereoBM.
    uniqueness : int
        ``uniquenessRatio`` in percent: the best cost must beat the runner-up by this margin.
    speckle_window, speckle_range : int
        Connected disparity blobs smaller than ``speckle_window`` pixels, with internal
        steps of at most ``speckle_range`` px, are invalidated; ``speckle_window = 0`` turns
        the filter off.
    lr_tolerance : int or None
        Left-right consistency tolerance in pixels (``disp12MaxDiff``); None turns it off.
        OpenCV's SGBM always checks with a tolerance of at least 1 px (0 acts as 1), so for
        SGBM None is realised as a tolerance as wide as the search range, which never rejects.
    use_colour : bool
        Match RGB instead of gray (SGBM only).
    fill_invalid : bool
        Fill invalid pixels along each scanline (epipolar line: rows, or columns for a
        vertical rig) from the farther (smaller-disparity)
        valid neighbour, the usual practice for Middlebury's dense evaluation. The
        filled pixels get confidence 0. Off for the estimator, which must not invent depth.
    texture_sigma : float
        Local gray-level standard deviation (0..255 scale) at which the texture
        confidence is 0.5.
    match_border : bool
        Also match the band of ``num_disparities`` columns along the left border
        (top border for a vertical rig), where the full search range does not fit
        and OpenCV gives no disparity: the pair is widened by that many columns
        copied from its border column before matching. A point the second camera
        sees gets its disparity however near the border it lies; one it cannot
        see (nearer the border than its disparity) meets only the copied
        columns, all alike: the uniqueness test rejects such matches, and any
        disparity pointing into the copies is dropped. Costs the matching of
        ``num_disparities`` more columns. Off: the band is left without
        disparity (NaN).
    refine_window : int
        Window (odd, pixels) of the sub-pixel refinement of the head's disparity
        (:func:`stereohead.frontend.refine.refine_disparity`, which the front end and pattern
        building run in the head box after :func:`compute_disparity`); 0 turns it off.
        11 px scored best of 5-15 px on renders of unseen people at 640x480 (see
        docs/benchmarks.md, "Depth quality").
        :func:`compute_disparity` itself does not refine.
    refine_method : {"plane", "step"}
        ``plane``: iterated Gauss-Newton with a plane fit per window (the default);
        ``step``: one plain Gauss-Newton step, the earlier default (see
        :mod:`stereohead.frontend.refine` and docs/benchmarks.md).
    """

    method: str = "sgbm"
    max_disparity: int = 64
    block_size: int = 5
    sgbm_mode: str = "3way"
    p1: int | None = None
    p2: int | None = None
    uniqueness: int = 10
    speckle_window: int = 100
    speckle_range: int = 2
    lr_tolerance: int | None = 1
    use_colour: bool = False
    fill_invalid: bool = False
    texture_sigma: float = 4.0
    match_border: bool = True
    refine_window: int = 11
    refine_method: str = "plane"

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, not {self.method!r}")
        if not _is_int(self.max_disparity) or not (1 <= self.max_disparity <= _MAX_SEARCH_RANGE):
            raise ValueError(f"max_disparity must be an int in [1, {_MAX_SEARCH_RANGE}], not {self.max_disparity!r}")
        min_block = _BM_MIN_BLOCK if self.method == "bm" else 1
        if (not _is_int(self.block_size) or self.block_size % 2 == 0
                or not (min_block <= self.block_size <= _MAX_BLOCK)):
            raise ValueError(f"block_size must be an odd int in [{min_block}, {_MAX_BLOCK}] for method "
                             f"{self.method!r}, not {self.block_size!r}")
        if self.sgbm_mode not in _SGBM_MODES:
            raise ValueError(f"sgbm_mode must be one of {tuple(_SGBM_MODES)}, not {self.sgbm_mode!r}")
        for name in ("p1", "p2"):
            value = getattr(self, name)
            if value is not None and (not _is_int(value) or value < 0):
                raise ValueError(f"{name} must be None or a non-negative int, not {value!r}")
        p1, p2 = self.penalties(3 if self.use_colour else 1)
        if p2 <= p1:
            raise ValueError(f"p2 ({p2}) must be larger than p1 ({p1})")
        if not _is_int(self.uniqueness) or not (0 <= self.uniqueness <= 100):
            raise ValueError(f"uniqueness must be an int percentage in [0, 100], not {self.uniqueness!r}")
        if not _is_int(self.speckle_window) or self.speckle_window < 0:
            raise ValueError(f"speckle_window must be a non-negative int, not {self.speckle_window!r}")
        if not _is_int(self.speckle_range) or self.speckle_range < 0:
            raise ValueError(f"speckle_range must be a non-negative int, not {self.speckle_range!r}")
        if self.speckle_window > 0 and self.speckle_range == 0:
            raise ValueError("speckle_range must be positive when speckle_window is on "
                             f"(speckle_window={self.speckle_window}, speckle_range=0)")
        if self.lr_tolerance is not None and (not _is_int(self.lr_tolerance) or self.lr_tolerance < 0):
            raise ValueError(f"lr_tolerance must be None or a non-negative int, not {self.lr_tolerance!r}")
        for name in ("use_colour", "fill_invalid", "match_border"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be a bool, not {getattr(self, name)!r}")
        if self.use_colour and self.method == "bm":
            raise ValueError("use_colour=True needs method='sgbm': StereoBM matches gray images only")
        if not _is_int(self.refine_window) or not (self.refine_window == 0 or (
                self.refine_window % 2 == 1 and 3 <= self.refine_window <= _MAX_REFINE_WINDOW)):
            raise ValueError(f"refine_window must be 0 (off) or an odd int in [3, {_MAX_REFINE_WINDOW}], "
                             f"not {self.refine_window!r}")
        if self.refine_method not in REFINE_METHODS:
            raise ValueError(f"refine_method must be one of {REFINE_METHODS}, not {self.refine_method!r}")
        sigma = self.texture_sigma
        if (not isinstance(sigma, (int, float, np.floating)) or isinstance(sigma, bool)
                or not math.isfinite(sigma) or sigma <= 0):
            raise ValueError(f"texture_sigma must be a positive finite number, not {sigma!r}")

    @classmethod
    def for_rig(cls, rig: StereoRig, nearest_m: float = NEAREST_DEPTH_M, **overrides) -> "StereoSettings":
        """Settings whose search range reaches depth ``nearest_m`` for ``rig`` and no nearer.

        The matcher's time grows with the search range, while the disparity of a depth
        grows with the image width: 64 px searches down to 0.4 m at 320x240 and 0.8 m at
        640x480 with the default rig, far nearer than a head is. This gives
        ``max_disparity = ceil(disparity(nearest_m))`` rounded up to a multiple of 16
        (at least 16), e.g. 32 at 320x240 and 48 at 640x480; ``overrides`` set any
        field, ``max_disparity`` included. :class:`~stereohead.frontend.pipeline.FrontEnd` and
        :func:`~stereohead.patterns.build.build_patterns` use it for their defaults.
        """
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        if not (isinstance(nearest_m, (int, float)) and math.isfinite(nearest_m) and nearest_m > 0):
            raise ValueError(f"nearest_m must be a positive number of metres, not {nearest_m!r}")
        reach = _round_up_16(search_range(rig, nearest_m))
        return cls(**{"max_disparity": reach, **overrides})

    @property
    def num_disparities(self) -> int:
        """The search range OpenCV gets: ``max_disparity`` rounded up to a multiple of 16."""
        return _round_up_16(self.max_disparity)

    @property
    def channels(self) -> int:
        """Channels the matcher sees: 3 for colour SGBM, else 1."""
        return 3 if self.use_colour else 1

    def penalties(self, channels: int | None = None) -> tuple[int, int]:
        """SGBM penalties (P1, P2), the defaults resolved for ``channels`` (default: :attr:`channels`)."""
        c = self.channels if channels is None else channels
        area = self.block_size * self.block_size
        p1 = 8 * c * area if self.p1 is None else int(self.p1)
        p2 = 32 * c * area if self.p2 is None else int(self.p2)
        return p1, p2

    def to_dict(self) -> dict:
        """Plain-Python dict of all fields (JSON-serialisable)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "StereoSettings":
        """Settings from :meth:`to_dict` output, as recorded with a model or pattern dataset.

        A key recorded before its field existed takes the value that reproduces what was
        done then (``match_border`` False, ``refine_window`` 0, ``refine_method``
        ``"step"``); other missing keys take their defaults.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown StereoSettings keys: {unknown}")
        return cls(**{**_BEFORE_RECORDED, **d})


def search_range(rig: StereoRig, min_depth: float) -> int:
    """The ``max_disparity`` that holds every point at least ``min_depth`` metres from ``rig``.

    The search costs time in proportion to its range, so it should end at the
    nearest distance the scene holds (the robot scenario's people stand 2.5 m or
    more away): ``floor(f * baseline / min_depth) + 1`` pixels, at least 1 (OpenCV
    then rounds it up to a multiple of 16).
    """
    if not isinstance(rig, StereoRig):
        raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
    if not (isinstance(min_depth, (int, float, np.floating)) and math.isfinite(min_depth) and min_depth > 0):
        raise ValueError(f"min_depth must be a positive number of metres, not {min_depth!r}")
    needed = math.floor(rig.disparity_focal * rig.baseline / min_depth) + 1
    if needed > _MAX_SEARCH_RANGE:
        raise ValueError(f"min_depth {min_depth} m needs a search range of {needed} px, more than "
                         f"{_MAX_SEARCH_RANGE}")
    return int(needed)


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
            mode=_SGBM_MODES[settings.sgbm_mode],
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
        :func:`matching_confidence`.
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
    if cols <= nd:
        along = "height" if orientation == "vertical" else "width"
        raise ValueError(f"image {along} {cols} px must exceed the search range num_disparities={nd}")
    if min(rows, cols) < settings.block_size:
        raise ValueError(f"image {rows}x{cols} is smaller than block_size={settings.block_size}")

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
    # Fill along the epipolar lines, i.e. before a vertical rig's disparity is turned back.
    dense = _fill_from_farther_neighbour(disparity) if settings.fill_invalid else disparity
    if orientation == "vertical":
        disparity = cv2.rotate(disparity, cv2.ROTATE_90_CLOCKWISE)
        dense = cv2.rotate(dense, cv2.ROTATE_90_CLOCKWISE) if settings.fill_invalid else disparity
    # Confidence of the matches alone: filled pixels get 0.
    confidence = matching_confidence(gray_left, disparity, settings)
    return DisparityMap(dense, confidence)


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
