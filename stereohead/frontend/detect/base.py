"""What the two head detectors share (robot side).

The head-size model, the detection record, box overlap, the distance band's test
(:func:`in_band`), and the input checks and small helpers both use.

The detectors themselves live in :mod:`stereohead.frontend.detect.disparity` and
:mod:`stereohead.frontend.detect.skin`; :mod:`stereohead.frontend.detect` is the public face of all three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereohead.distance import check_distance
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["HeadSizeModel", "HeadDetection", "box_iou", "in_band", "head_distance", "BAND_NEAR_SLACK_M",
           "BAND_FAR_SLACK"]

_LOG_2PI = math.log(2.0 * math.pi)

#: A band is of camera-to-head distances (to the head's centre, as renders place it); a head's depth
#: is the median depth of what the detector saw of it: its surface, and a hand before it, nearer by
#: this much at most, metres.
BAND_NEAR_SLACK_M = 0.25
#: ...and at the far end, where one step of disparity is a large step of depth, farther by this
#: share of the band's far end at most.
BAND_FAR_SLACK = 0.05


def head_distance(depth: float, box, rig: StereoRig) -> float:
    """Camera-to-head distance (m) of a head ``depth`` m deep whose box ``x0, y0, x1, y1`` is in ``rig``'s image.

    Depth is along the optical axis; a head off the axis is farther than its depth, by the
    length of its ray per unit depth through the box's centre.
    """
    x0, y0, x1, y1 = (float(v) for v in np.asarray(box).reshape(4))
    u, v = (x0 + x1) / 2.0 - rig.cx, (y0 + y1) / 2.0 - rig.cy
    return float(depth) * math.sqrt(1.0 + (u / rig.fx) ** 2 + (v / rig.fy) ** 2)


def in_band(distance: float, band: tuple[float, float] | None) -> bool:
    """Whether a head ``distance`` m away (:func:`head_distance`) belongs to the camera-to-head ``band`` (lo, hi).

    True for any finite distance when ``band`` is None. The one test of "inside the band given"
    for every detector and for the benches that score them (see :data:`BAND_NEAR_SLACK_M`,
    :data:`BAND_FAR_SLACK`).
    """
    if not math.isfinite(distance):
        return False
    if band is None:
        return True
    lo, hi = band
    return lo - BAND_NEAR_SLACK_M <= distance <= hi * (1.0 + BAND_FAR_SLACK)


@dataclass(frozen=True)
class HeadSizeModel:
    """Real-world size of a head box, one Gaussian per dimension (metres).

    The defaults are the ground-truth head boxes of the rendered heads (hair and
    ears included), measured as ``box size * median head depth / focal length``
    over the 300 portrait samples of the benchmark sets (identities 0-79).

    Parameters
    ----------
    width_mean, width_std : float
        Box width, metres.
    height_mean, height_std : float
        Box height, metres.
    """

    width_mean: float = 0.22
    width_std: float = 0.035
    height_mean: float = 0.27
    height_std: float = 0.045

    def __post_init__(self) -> None:
        for name in ("width_mean", "width_std", "height_mean", "height_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"HeadSizeModel.{name} must be a positive finite number, not {value!r}")

    def log_likelihood(self, width_m: float, height_m: float) -> float:
        """Log density of a ``width_m`` x ``height_m`` box under the two Gaussians (-inf for NaN)."""
        if not (math.isfinite(width_m) and math.isfinite(height_m)):
            return -math.inf
        zw = (width_m - self.width_mean) / self.width_std
        zh = (height_m - self.height_mean) / self.height_std
        return -0.5 * (zw * zw + zh * zh) - math.log(self.width_std * self.height_std) - _LOG_2PI

    def distance(self, width_m: float, height_m: float) -> float:
        """Mahalanobis distance (standard deviations) of a box size from the mean; inf for NaN."""
        if not (math.isfinite(width_m) and math.isfinite(height_m)):
            return math.inf
        return math.hypot((width_m - self.width_mean) / self.width_std, (height_m - self.height_mean) / self.height_std)

    def with_pixel_error(self, depth_m: float, rig: StereoRig, pixels: float) -> "HeadSizeModel":
        """The model of a size *measured* ``depth_m`` away with an edge error of ``pixels``.

        Each standard deviation grows by the metric size of the pixel error,
        ``sqrt(std**2 + (pixels * depth / f)**2)``: a far head spans few pixels,
        so one pixel of a blurred silhouette is a larger share of it.
        """
        if not (depth_m > 0):
            raise ValueError(f"depth must be positive, got {depth_m!r}")
        ew, eh = pixels * depth_m / rig.fx, pixels * depth_m / rig.fy
        return HeadSizeModel(self.width_mean, math.hypot(self.width_std, ew),
                             self.height_mean, math.hypot(self.height_std, eh))

    def log_likelihood_at(self, sigmas: float) -> float:
        """Log-likelihood of a box ``sigmas`` standard deviations (Mahalanobis) from the mean."""
        return self.log_likelihood(self.width_mean + sigmas * self.width_std, self.height_mean)

    def expected_pixels(self, depth_m: float, rig: StereoRig) -> tuple[float, float]:
        """Mean box size ``(width_px, height_px)`` of a head ``depth_m`` metres from the left camera."""
        if not (depth_m > 0):
            raise ValueError(f"depth must be positive to project a head size, got {depth_m!r}")
        return rig.fx * self.width_mean / depth_m, rig.fy * self.height_mean / depth_m


@dataclass(frozen=True)
class HeadDetection:
    """What a detector found in one frame.

    Attributes
    ----------
    found : bool
    box : (4,) int32 or None
        ``x0, y0, x1, y1`` (exclusive ends) in the left image.
    mask : (H, W) bool or None
        The head pixels the method found (disparity: the head's feature mass;
        skin: the skin blob, i.e. the face mask).
    depth : float
        Median head depth, metres; NaN when not found.
    score : float
        Method-specific plausibility, higher is better (both methods: the size
        log-likelihood); NaN when not found.
    method : str
    """

    found: bool
    box: np.ndarray | None
    mask: np.ndarray | None
    depth: float
    score: float
    method: str

    @classmethod
    def none(cls, method: str) -> "HeadDetection":
        """The "no head" answer of ``method``."""
        return cls(False, None, None, math.nan, math.nan, method)


def box_iou(a, b) -> float:
    """Intersection over union of two boxes ``x0, y0, x1, y1`` (exclusive ends).

    0 if either box is None or empty (``x1 <= x0`` or ``y1 <= y0``, e.g. the -1s
    of an empty ground-truth mask).
    """
    if a is None or b is None:
        return 0.0
    ax0, ay0, ax1, ay1 = (float(v) for v in np.asarray(a).reshape(4))
    bx0, by0, bx1, by1 = (float(v) for v in np.asarray(b).reshape(4))
    area_a = (ax1 - ax0) * (ay1 - ay0)
    area_b = (bx1 - bx0) * (by1 - by0)
    if ax1 <= ax0 or ay1 <= ay0 or bx1 <= bx0 or by1 <= by0:
        return 0.0
    iw = min(ax1, bx1) - max(ax0, bx0)
    ih = min(ay1, by1) - max(ay0, by0)
    if iw <= 0 or ih <= 0:
        return 0.0
    inter = iw * ih
    return float(inter / (area_a + area_b - inter))


def check_band(band) -> tuple[float, float] | None:
    """``band`` as ``(lo, hi)`` floats, or None; the one rule: :func:`~stereohead.distance.check_distance`."""
    return None if band is None else check_distance(band)


def check_inputs(left: np.ndarray, dmap: DisparityMap, rig: StereoRig, need_colour: bool) -> None:
    """ValueError naming what does not fit: image type/shape, disparity map shape, rig size."""
    if not isinstance(left, np.ndarray) or left.dtype != np.uint8:
        raise ValueError(f"left image must be a uint8 numpy array, got "
                         f"{getattr(left, 'dtype', type(left).__name__)}")
    if need_colour and not (left.ndim == 3 and left.shape[2] == 3):
        raise ValueError(f"skin detection needs an (H, W, 3) RGB left image, got shape {left.shape}")
    if not (left.ndim == 2 or (left.ndim == 3 and left.shape[2] == 3)):
        raise ValueError(f"left image must be (H, W) gray or (H, W, 3) RGB, got shape {left.shape}")
    if not hasattr(dmap, "disparity") or not hasattr(dmap, "confidence"):
        raise ValueError(f"dmap must be a DisparityMap, not {type(dmap).__name__}")
    if dmap.disparity.shape != left.shape[:2]:
        raise ValueError(f"disparity map {dmap.disparity.shape} and left image {left.shape[:2]} differ in size")
    if (rig.height, rig.width) != left.shape[:2]:
        raise ValueError(f"left image is {left.shape[1]}x{left.shape[0]}, the rig's calibration is for "
                         f"{rig.width}x{rig.height}")


def median(values: np.ndarray) -> float:
    """Median (upper of the two middle values for an even count; NaN if empty), cheaper than np.median."""
    if values.size == 0:
        return math.nan
    k = values.size // 2
    return float(np.partition(values, k)[k])


def central_disparity(dmap: DisparityMap, box) -> tuple[float, float]:
    """Median disparity of the central half of ``box`` (a face's), and the share of its pixels that have one.

    The median is NaN where none has; a face's edges mix it with the background, its centre does not.
    """
    x0, y0, x1, y1 = (int(v) for v in np.asarray(box).reshape(4))
    qw, qh = (x1 - x0) // 4, (y1 - y0) // 4
    centre = dmap.disparity[y0 + qh:y1 - qh, x0 + qw:x1 - qw]
    values = centre[centre > 0]  # NaN compares False: dropped
    return median(values), values.size / max(centre.size, 1)


def clip_box(x0: float, y0: float, x1: float, y1: float, width: int, height: int) -> np.ndarray:
    """The box ``x0, y0, x1, y1`` rounded to pixels and clipped to a ``width`` x ``height`` image, (4,) int32."""
    # In Python's ints, then one array: the detector makes a box per mass, and numpy's clip of
    # four numbers costs many times this.
    return np.array([min(max(round(x0), 0), width), min(max(round(y0), 0), height),
                     min(max(round(x1), 0), width), min(max(round(y1), 0), height)], dtype=np.int32)

