"""Settings of the disparity matcher and the search range a rig's heads need (robot side).

:class:`StereoSettings` is the contract between whoever makes disparity (the
estimator's front end, pattern building) and :func:`stereohead.frontend.stereo.compute_disparity`;
it is recorded with pattern datasets and models, so that the estimator matches as the
training patterns were matched.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import cv2
import numpy as np

from stereohead.errors import UserError
from stereohead.rig import StereoRig

__all__ = [
    "NEAREST_DEPTH_M",
    "FACE_AHEAD_OF_PIVOT_M",
    "REFINE_METHODS",
    "SGBM_MODES",
    "nearest_depth",
    "StereoSettings",
    "search_range",
]

_METHODS = ("sgbm", "bm")
SGBM_MODES = {
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}
# OpenCV's limits: StereoBM blocks are 5..255 px, SGBM's 1..255 px (it needs odd sizes too).
_MAX_BLOCK = 255
_BM_MIN_BLOCK = 5
# A search range beyond this is no longer a stereo rig, it is a typo.
_MAX_SEARCH_RANGE = 1024
_MAX_REFINE_WINDOW = 31
#: Sub-pixel refinement methods (see :mod:`stereohead.frontend.refine`).
REFINE_METHODS = ("plane", "step")
#: What settings recorded before a field existed (a model's or a pattern dataset's) were made
#: with: the field's value that reproduces them, not today's default.
_BEFORE_RECORDED = {"match_border": False, "refine_window": 0, "refine_method": "step", "full_size_range": 0}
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
        raise UserError(f"a distance band needs 0 < lo < hi metres, got {lo}:{hi}")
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
    full_size_range : int
        The part ``[0, full_size_range)`` of the search range matched at the full image
        size; disparities beyond it (rounded up to a multiple of 16) are taken from a match
        of the pair at half size (:func:`cv2.pyrDown`), which searches half as many
        disparities on a quarter of the pixels. Only surfaces nearer than the full-size
        part reaches come from the half-size match, and a head that near spans many
        pixels even at half size. 0 (default), or a value at least ``max_disparity``:
        the whole range at full size. :meth:`for_rig` sets it where a near band widens
        the range beyond what the default band needs.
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
    full_size_range: int = 0

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise UserError(f"method must be one of {_METHODS}, not {self.method!r}")
        if not _is_int(self.max_disparity) or not (1 <= self.max_disparity <= _MAX_SEARCH_RANGE):
            raise UserError(f"max_disparity must be an int in [1, {_MAX_SEARCH_RANGE}], not {self.max_disparity!r}")
        min_block = _BM_MIN_BLOCK if self.method == "bm" else 1
        if (not _is_int(self.block_size) or self.block_size % 2 == 0
                or not (min_block <= self.block_size <= _MAX_BLOCK)):
            raise UserError(f"block_size must be an odd int in [{min_block}, {_MAX_BLOCK}] for method "
                             f"{self.method!r}, not {self.block_size!r}")
        if self.sgbm_mode not in SGBM_MODES:
            raise UserError(f"sgbm_mode must be one of {tuple(SGBM_MODES)}, not {self.sgbm_mode!r}")
        for name in ("p1", "p2"):
            value = getattr(self, name)
            if value is not None and (not _is_int(value) or value < 0):
                raise UserError(f"{name} must be None or a non-negative int, not {value!r}")
        p1, p2 = self.penalties(3 if self.use_colour else 1)
        if p2 <= p1:
            raise UserError(f"p2 ({p2}) must be larger than p1 ({p1})")
        if not _is_int(self.uniqueness) or not (0 <= self.uniqueness <= 100):
            raise UserError(f"uniqueness must be an int percentage in [0, 100], not {self.uniqueness!r}")
        if not _is_int(self.speckle_window) or self.speckle_window < 0:
            raise UserError(f"speckle_window must be a non-negative int, not {self.speckle_window!r}")
        if not _is_int(self.speckle_range) or self.speckle_range < 0:
            raise UserError(f"speckle_range must be a non-negative int, not {self.speckle_range!r}")
        if self.speckle_window > 0 and self.speckle_range == 0:
            raise UserError("speckle_range must be positive when speckle_window is on "
                             f"(speckle_window={self.speckle_window}, speckle_range=0)")
        if self.lr_tolerance is not None and (not _is_int(self.lr_tolerance) or self.lr_tolerance < 0):
            raise UserError(f"lr_tolerance must be None or a non-negative int, not {self.lr_tolerance!r}")
        for name in ("use_colour", "fill_invalid", "match_border"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise UserError(f"{name} must be a bool, not {getattr(self, name)!r}")
        if self.use_colour and self.method == "bm":
            raise UserError("use_colour=True needs method='sgbm': StereoBM matches gray images only")
        if not _is_int(self.refine_window) or not (self.refine_window == 0 or (
                self.refine_window % 2 == 1 and 3 <= self.refine_window <= _MAX_REFINE_WINDOW)):
            raise UserError(f"refine_window must be 0 (off) or an odd int in [3, {_MAX_REFINE_WINDOW}], "
                             f"not {self.refine_window!r}")
        if self.refine_method not in REFINE_METHODS:
            raise UserError(f"refine_method must be one of {REFINE_METHODS}, not {self.refine_method!r}")
        if not _is_int(self.full_size_range) or not (0 <= self.full_size_range <= _MAX_SEARCH_RANGE):
            raise UserError(f"full_size_range must be 0 (off) or an int in [1, {_MAX_SEARCH_RANGE}], "
                             f"not {self.full_size_range!r}")
        sigma = self.texture_sigma
        if (not isinstance(sigma, (int, float, np.floating)) or isinstance(sigma, bool)
                or not math.isfinite(sigma) or sigma <= 0):
            raise UserError(f"texture_sigma must be a positive finite number, not {sigma!r}")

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

        A ``nearest_m`` nearer than :data:`NEAREST_DEPTH_M` matches the range the default
        band needs at full size and the rest at half size (``full_size_range``): the
        nearer heads that the extra range is for are large in the image.
        """
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        if not (isinstance(nearest_m, (int, float)) and math.isfinite(nearest_m) and nearest_m > 0):
            raise UserError(f"nearest_m must be a positive number of metres, not {nearest_m!r}")
        reach = _round_up_16(search_range(rig, nearest_m))
        default_reach = _round_up_16(search_range(rig, NEAREST_DEPTH_M))
        full_size = default_reach if reach > default_reach else 0
        return cls(**{"max_disparity": reach, "full_size_range": full_size, **overrides})

    @property
    def full_size_disparities(self) -> int:
        """The search range matched at full size (a multiple of 16): all of it unless ``full_size_range`` splits it."""
        full_size = _round_up_16(self.full_size_range)
        return full_size if 0 < full_size < self.num_disparities else self.num_disparities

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
        ``"step"``, ``full_size_range`` 0); other missing keys take their defaults.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise UserError(f"unknown StereoSettings keys: {unknown}")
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
        raise UserError(f"min_depth {min_depth} m needs a search range of {needed} px, more than "
                         f"{_MAX_SEARCH_RANGE}")
    return int(needed)
