"""Automatic head detection in the left image of a stereo pair (robot side, never sees ground truth).

Two methods, after the two seed papers:

``disparity`` (:class:`DisparityHeadDetector`, Jun, Park and Lee, section 2.3)
    The confidence-thresholded disparity ("morphological feature", eq. 1) is
    cleaned by a neighbourhood noise filter and a median filter and split into
    masses at disparity jumps. The head is the top of a mass whose real-world
    size, from the median head depth and the intercept theorem, fits the
    head-size model, that stands in front of its surroundings and sits on a
    body; of those, the nearest (the topmost among about equally near ones).
    Stateless between frames.
``skin`` (:class:`SkinHeadDetector`, Seemann, Nickel and Stiefelhagen, section 2.1.1)
    A skin colour model, the ratio of a skin histogram H+ to a non-skin
    histogram H-, is initialised without a manual step from a Viola-Jones
    frontal face and adapted over the sequence. Skin blobs from morphological
    filtering are compared, at their stereo depth, with a face-size model of
    Gaussians; the head box is the expected head size at the depth of the best
    blob, placed on it.

Both report "no head" (``found=False``) rather than inventing one. The disparity
method cannot see a head where the matcher gives no disparity, e.g. in the band
of ``num_disparities`` columns at the left border (64 px with the default
StereoSettings): a head touching that band is reported as not found. Boxes are
``x0, y0, x1, y1`` int32 with exclusive ends, in left-image pixels, meant to
cover the whole head (hair and ears included, neck excluded) like the
ground-truth ``head_box`` of :mod:`stereohead.render.dataset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .rig import StereoRig
from .stereo import DisparityMap, morphological_feature

__all__ = [
    "HeadSizeModel", "HeadDetection", "SkinColourModel", "DisparityHeadDetector", "SkinHeadDetector",
    "DETECTORS", "DEFAULT_DETECTOR", "make_detector", "box_iou",
]

_LOG_2PI = math.log(2.0 * math.pi)


# --------------------------------------------------------------------------- shared pieces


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


def _check_inputs(left: np.ndarray, dmap: DisparityMap, rig: StereoRig, need_colour: bool) -> None:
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


def _disparity_to_depth(rig: StereoRig, disparity: float) -> float:
    return rig.disparity_focal * rig.baseline / disparity if disparity > 0 else math.nan


def _trimmed_extent(cols: np.ndarray, width: int, trim: float = 0.01) -> tuple[float, float]:
    """Columns ``[first, last + 1)`` spanned by ``cols`` (ints in [0, width)), ``trim`` of them
    ignored on each side as strays; (0, 0) if empty."""
    if cols.size == 0:
        return 0.0, 0.0
    cumulative = np.cumsum(np.bincount(cols, minlength=width))
    first = float(np.searchsorted(cumulative, trim * cols.size, side="right"))
    last = float(np.searchsorted(cumulative, (1.0 - trim) * cols.size, side="left"))
    return first, last + 1.0


def _median(values: np.ndarray) -> float:
    """Median (upper of the two middle values for an even count; NaN if empty), cheaper than np.median."""
    if values.size == 0:
        return math.nan
    k = values.size // 2
    return float(np.partition(values, k)[k])


def _matched_region(valid: np.ndarray) -> tuple[int, int, int, int]:
    """Bounding box (x0, y0, x1, y1, exclusive) of the pixels with a disparity; the whole map if none."""
    cols = np.flatnonzero(valid.any(axis=0))
    rows = np.flatnonzero(valid.any(axis=1))
    if cols.size == 0:
        return 0, 0, valid.shape[1], valid.shape[0]
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def _clip_box(x0: float, y0: float, x1: float, y1: float, width: int, height: int) -> np.ndarray:
    box = np.array([round(x0), round(y0), round(x1), round(y1)], dtype=np.int64)
    box[[0, 2]] = np.clip(box[[0, 2]], 0, width)
    box[[1, 3]] = np.clip(box[[1, 3]], 0, height)
    return box.astype(np.int32)


# --------------------------------------------------------------------------- disparity (paper 2)


@dataclass(frozen=True)
class HeadCandidate:
    """The head hypothesis at the top of one feature mass (before the plausibility tests).

    Attributes
    ----------
    box : (4,) int32
        ``x0, y0, x1, y1`` (exclusive ends).
    depth : float
        Median depth of the mass in the head band, metres.
    log_likelihood : float
        Of the box's real-world size under the head-size model (widened by the
        pixel error at this depth).
    size_sigma : float
        Mahalanobis distance of that size from the model's mean.
    fill : float
        Share of the box covered by the mass.
    crown : float
        Width of the mass in the top quarter of the box over the box width.
    farther : float
        Share of the features around the box (left, right, above) that lie
        farther than the head; NaN when there are fewer than ``min_surround``,
        or when not measured because size or fill already failed.
    body : float
        Share of the region below the box with features at least as near as the
        head (neck and shoulders, at most ``body_depth`` behind it); NaN when not measured.
    cut : bool
        The box touches the left, top or right edge of the region the matcher
        covers (image border, or the band a search range leaves without
        disparity): the head may extend beyond it and cannot be measured.
    pixels : (N, 2) intp
        Row, column of the mass's pixels inside the box.
    """

    box: np.ndarray
    depth: float
    log_likelihood: float
    size_sigma: float
    fill: float
    crown: float
    farther: float
    body: float
    cut: bool
    pixels: np.ndarray


class DisparityHeadDetector:
    """Head detection from the confidence-thresholded disparity alone (paper 2, section 2.3).

    Steps: feature map (eq. 1) -> neighbourhood noise filter -> median filter ->
    masses (connected feature pixels, cut where the disparity jumps) -> for each
    mass, the head hypothesis at its top (:class:`HeadCandidate`): depth from the
    median disparity of the head band, width from the mass, height from the
    head-size model at that depth -> the tests of :meth:`plausible` -> the
    nearest plausible head (the user in front hides the room), the topmost of
    those within ``depth_tier`` of it.

    Parameters
    ----------
    rig : StereoRig
        Calibration of the pair the disparity maps come from.
    confidence_threshold : float
        Matching confidence a disparity must exceed to be a feature pixel (eq. 1).
    size_model : HeadSizeModel
        Real-world head box size.
    max_size_sigma : float
        Heads whose measured size lies further than this (Mahalanobis) from the
        size model, widened by ``pixel_error``, are rejected; that is, whose size
        log-likelihood is below the likelihood at this distance.
    pixel_error : float
        Uncertainty of the measured box edges, pixels (silhouettes are blurred by
        the matching window).
    neighbour_window : int
        Side of the square neighbourhood of the noise filter, pixels (odd).
    min_neighbours : float
        Share of that neighbourhood that must be feature pixels for a feature pixel to stay.
    jump : float
        Relative disparity step within ``jump_window`` that separates two masses
        (a head from the shelf behind it).
    jump_window : int
        Side of the square window over which the step is measured, pixels (odd).
    min_fill : float
        Share of the head box the mass must cover.
    margin : float
        Relative disparity by which a surrounding feature must be smaller than
        the head's to count as farther (0.08: 0.16 m behind a head at 2 m).
    min_farther : float
        Share of the surrounding features that must be farther than the head.
    min_surround : int
        Surrounding features needed to tell whether the head stands in front of
        them; with fewer (a texture-less wall) the test cannot object.
    min_body : float
        Share of the region below the box that must hold features no more than
        ``body_depth`` behind the head (neck, shoulders).
    body_depth : float
        How far behind the head's median depth the neck and shoulders may be, metres.
    min_crown : float
        Width of the top quarter of the head over the head's width at least; a
        small blob on a wide body is not a head.
    height_factor : float
        Box height as a multiple of the model's mean head height at the head depth
        (disparity cannot tell the chin from the neck).
    depth_tier : float
        Of the plausible heads, those within this relative depth of the nearest
        compete, and the topmost wins.
    max_depth : float
        Far end of the working space, metres: farther masses are not looked at
        (at 5 m a 9 cm baseline gives about 5 px of disparity).
    """

    name = "disparity"

    def __init__(self, rig: StereoRig, *, confidence_threshold: float = 0.5,
                 size_model: HeadSizeModel = HeadSizeModel(), max_size_sigma: float = 3.0,
                 pixel_error: float = 2.0, neighbour_window: int = 5, min_neighbours: float = 0.4,
                 jump: float = 0.08, min_fill: float = 0.35, margin: float = 0.08, min_farther: float = 0.5,
                 min_surround: int = 20, min_body: float = 0.15, height_factor: float = 1.0,
                 jump_window: int = 7, depth_tier: float = 0.1, max_depth: float = 5.0,
                 min_crown: float = 0.5, body_depth: float = 0.25):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        if not isinstance(size_model, HeadSizeModel):
            raise ValueError(f"size_model must be a HeadSizeModel, not {type(size_model).__name__}")
        for name, value in (("confidence_threshold", confidence_threshold), ("min_neighbours", min_neighbours),
                            ("min_fill", min_fill), ("min_body", min_body), ("min_farther", min_farther),
                            ("margin", margin), ("jump", jump), ("min_crown", min_crown)):
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], not {value!r}")
        for name, value in (("max_size_sigma", max_size_sigma), ("height_factor", height_factor),
                            ("max_depth", max_depth), ("body_depth", body_depth)):
            if not (value > 0):
                raise ValueError(f"{name} must be positive, not {value!r}")
        for name, value in (("pixel_error", pixel_error), ("depth_tier", depth_tier),
                            ("min_surround", min_surround)):
            if not (value >= 0):
                raise ValueError(f"{name} must be >= 0, not {value!r}")
        for name, value, smallest in (("neighbour_window", neighbour_window, 1), ("jump_window", jump_window, 3)):
            if not isinstance(value, (int, np.integer)) or value < smallest or value % 2 == 0:
                raise ValueError(f"{name} must be an odd number of pixels >= {smallest}, not {value!r}")
        self.rig = rig
        self.confidence_threshold = float(confidence_threshold)
        self.size_model = size_model
        self.max_size_sigma = float(max_size_sigma)
        self.pixel_error = float(pixel_error)
        self.neighbour_window = int(neighbour_window)
        self.min_neighbours = float(min_neighbours)
        self.jump = float(jump)
        self.jump_window = int(jump_window)
        self.min_fill = float(min_fill)
        self.margin = float(margin)
        self.min_farther = float(min_farther)
        self.min_surround = int(min_surround)
        self.min_body = float(min_body)
        self.min_crown = float(min_crown)
        self.body_depth = float(body_depth)
        self.height_factor = float(height_factor)
        self.depth_tier = float(depth_tier)
        self.max_depth = float(max_depth)
        # Masses smaller than a third of the box of the smallest head at the far end of the
        # working space cannot hold one.
        w_far, h_far = size_model.expected_pixels(max_depth, rig)
        self.min_mass = max(8, int(w_far * h_far * min_fill / 3))

    def reset(self) -> None:
        """Nothing to forget: the method keeps no state between frames."""

    def feature_disparity(self, dmap: DisparityMap) -> np.ndarray:
        """Median-filtered constrained disparity after the noise filter, float32 pixels; 0: no feature.

        Feature pixels (eq. 1) of which fewer than ``min_neighbours`` of the
        ``neighbour_window`` neighbourhood are features are noise and dropped.
        Values are quantised to the matcher's 1/16 px.
        """
        return self._feature_disparity16(dmap).astype(np.float32) * np.float32(1.0 / 16.0)

    def _feature_disparity16(self, dmap: DisparityMap) -> np.ndarray:
        """:meth:`feature_disparity` in uint16 units of 1/16 px, in which OpenCV filters fastest."""
        feature = morphological_feature(dmap, self.confidence_threshold).view(np.uint8)
        k = self.neighbour_window
        count = cv2.boxFilter(feature, cv2.CV_16U, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
        keep = cv2.compare(count, math.ceil(self.min_neighbours * k * k - 1e-9), cv2.CMP_GE)
        keep = cv2.bitwise_and(keep, feature)  # feature is 0/1, keep 0/255: 0/1
        kept = np.zeros(feature.shape, np.float32)
        cv2.copyTo(dmap.disparity, keep, kept)  # NaN is never a feature, so none is copied
        # The median of the paper's step 4 (3x3), applied to the map so that the depth of every
        # mass and the jumps between masses are free of single-pixel outliers.
        return cv2.medianBlur(cv2.multiply(kept, 16.0, dtype=cv2.CV_16U), 3)

    def masses(self, disparity: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """Connected feature masses, split where the disparity jumps: ``(count, labels, stats)``.

        ``disparity`` is :meth:`feature_disparity` (float32 px) or its uint16
        1/16 px form; ``labels`` and ``stats`` as
        :func:`cv2.connectedComponentsWithStats` gives them (label 0: no feature).
        """
        d = disparity if disparity.dtype == np.uint16 else cv2.multiply(disparity, 16.0, dtype=cv2.CV_16U)
        k = np.ones((self.jump_window, self.jump_window), np.uint8)
        # A pixel much farther than the nearest feature within the window lies on the far side
        # of a depth edge, or on the ramp a matcher smears an edge into over a few pixels (which
        # would bridge a test between direct neighbours), so it is cut; the near side, the
        # head, keeps its full outline.
        nearest = cv2.dilate(d, k).astype(np.float32)
        step = cv2.compare(nearest - d.astype(np.float32), nearest * np.float32(self.jump), cv2.CMP_GT)
        mass = cv2.subtract(cv2.compare(d, 0, cv2.CMP_GT), step)
        mass = cv2.morphologyEx(mass, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        # 8-connected, with OpenCV's fastest labelling for it (BBDT): labelling is the
        # costliest step of the detector.
        n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(mass, 8, cv2.CV_32S, cv2.CCL_BBDT)
        return n, labels, stats

    def _worth_a_look(self, n: int, labels: np.ndarray, stats: np.ndarray,
                      disparity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Labels of the masses big enough, at their rough depth, to hold the smallest plausible head,
        and their rough (mean) disparities.

        The rough depth is the mean disparity on a coarse pixel grid: cheap, and
        only used to skip masses that are clearly too small.
        """
        grid_labels = labels[::4, ::4].ravel()
        sums = np.bincount(grid_labels, weights=disparity[::4, ::4].ravel(), minlength=n)
        counts = np.bincount(grid_labels, minlength=n)
        mean_d = np.divide(sums, counts, out=np.zeros(n), where=counts > 0)
        rig, model, sig = self.rig, self.size_model, self.max_size_sigma
        # Head size (pixels) per pixel of disparity: f * size / z = f * size * d / (f_d * b).
        per_d = 1.0 / (rig.disparity_focal * rig.baseline)
        min_w = rig.fx * max(model.width_mean - sig * model.width_std, 0.02) * per_d * mean_d
        min_h = rig.fy * max(model.height_mean - sig * model.height_std, 0.02) * per_d * mean_d
        min_d = rig.disparity_focal * rig.baseline / self.max_depth
        # 80 % of the smallest head: the rough depth may be that of a nearer body.
        ok = ((mean_d >= min_d) & (stats[:, cv2.CC_STAT_WIDTH] >= 0.8 * min_w)
              & (stats[:, cv2.CC_STAT_HEIGHT] >= 0.8 * min_h)
              & (stats[:, cv2.CC_STAT_AREA] >= np.maximum(self.min_mass, 0.64 * self.min_fill * min_w * min_h)))
        ok[0] = False
        labels_ok = np.flatnonzero(ok)
        return labels_ok, mean_d[labels_ok]

    def candidate(self, labels: np.ndarray, stats: np.ndarray, disparity: np.ndarray, label: int,
                  region: tuple[int, int, int, int] | None = None,
                  beyond: float = math.inf) -> HeadCandidate | None:
        """The head hypothesis at the top of mass ``label``; None if the mass has no usable top.

        ``region`` (x0, y0, x1, y1, exclusive) is where the matcher could find
        disparities at all (default: the whole map); a box touching its left,
        top or right edge is marked ``cut``. Masses whose top is clearly farther
        than ``beyond`` metres are skipped (None).
        """
        rig, model = self.rig, self.size_model
        x, y, w, h, _ = (int(v) for v in stats[label])
        # Only the top of the mass matters: look at rows down to twice the tallest head
        # at the depth of the mass's top row.
        top = disparity[y, x:x + w][labels[y, x:x + w] == label]
        z_top = _disparity_to_depth(rig, float(top.max())) if top.size else math.nan
        # A face can be ~15 cm nearer than the top of its head.
        if not math.isfinite(z_top) or z_top - 0.15 > beyond:
            return None
        sig = self.max_size_sigma
        tallest = rig.fy * (model.height_mean + sig * model.height_std) / z_top
        # The top row is the nearest part of the head at most ~15 cm in front of its median.
        shortest = rig.fy * (model.height_mean - sig * model.height_std) / (z_top + 0.15)
        narrowest = rig.fx * (model.width_mean - sig * model.width_std) / (z_top + 0.15)
        if h < shortest or w < narrowest:
            return None
        h = min(h, math.ceil(2.0 * tallest))
        sub = labels[y:y + h, x:x + w] == label
        rows, cols = np.nonzero(sub)  # row-major: the first pixels are the top of the mass
        values = disparity[y:y + h, x:x + w][rows, cols]
        # Depth from the top of the mass first, then from the head band that depth implies.
        z = _disparity_to_depth(rig, _median(values[: max(16, len(values) // 8)]))
        if not math.isfinite(z):
            return None
        _, h_px = model.expected_pixels(z, rig)
        z = _disparity_to_depth(rig, _median(values[: np.searchsorted(rows, 0.8 * h_px)]))
        if not math.isfinite(z):
            return None
        _, h_px = model.expected_pixels(z, rig)
        n_upper = int(np.searchsorted(rows, 0.7 * h_px))
        if n_upper < 8:
            return None
        x0, x1 = _trimmed_extent(cols[:n_upper], w)  # the upper head, above the shoulders
        x0, x1 = x + x0, x + x1
        # The crown (top quarter of a head) is nearly as wide as the head; a small blob on
        # a wide body, whose band takes in the shoulders, is not.
        c0, c1 = _trimmed_extent(cols[: int(np.searchsorted(rows, h_px / 4.0))], w)
        crown = (c1 - c0) / max(x1 - x0, 1.0)
        y1 = y + min(self.height_factor * h_px, float(stats[label, cv2.CC_STAT_HEIGHT]))
        measured = model.with_pixel_error(z, rig, self.pixel_error)
        width_m, height_m = (x1 - x0) * z / rig.fx, (y1 - y) * z / rig.fy
        log_likelihood = measured.log_likelihood(width_m, height_m)
        size_sigma = measured.distance(width_m, height_m)
        box = _clip_box(x0, y, x1, y1, rig.width, rig.height)
        inside = (rows < box[3] - y) & (cols >= box[0] - x) & (cols < box[2] - x)
        area = max(1, int((box[2] - box[0]) * (box[3] - box[1])))
        fill = float(np.count_nonzero(inside)) / area
        pixels = np.stack([y + rows[inside], x + cols[inside]], axis=1)
        rx0, ry0, rx1, _ = region if region is not None else (0, 0, labels.shape[1], labels.shape[0])
        cut = bool(box[0] <= rx0 or box[1] <= ry0 or box[2] >= rx1)
        if size_sigma > self.max_size_sigma or fill < self.min_fill or crown < self.min_crown:
            # Already implausible: the costlier surroundings are not measured.
            return HeadCandidate(box, z, log_likelihood, size_sigma, fill, crown, math.nan, math.nan, cut, pixels)
        head_disparity = rig.disparity_focal * rig.baseline / z
        farther = self._farther_share(labels, disparity, box, label, head_disparity)
        body = self._body_share(disparity, box, z)
        return HeadCandidate(box, z, log_likelihood, size_sigma, fill, crown, farther, body, cut, pixels)

    def _farther_share(self, labels: np.ndarray, disparity: np.ndarray, box: np.ndarray, label: int,
                       head_disparity: float) -> float:
        """Share of the features left of, right of and above the box that lie farther than the head.

        A head stands in front of its background; the top of a wall, shelf or
        floor patch does not.
        """
        x0, y0, x1, y1 = (int(v) for v in box)
        w, h = x1 - x0, y1 - y0
        # The lower part of the box's sides is left out: shoulders are not background.
        ox0, oy0 = max(0, x0 - w // 2), max(0, y0 - h // 3)
        ox1, oy1 = min(labels.shape[1], x1 + w // 2), y0 + (3 * h) // 5
        around_d = disparity[oy0:oy1, ox0:ox1]
        around = (around_d > 0) & (labels[oy0:oy1, ox0:ox1] != label)
        around[y0 - oy0:, x0 - ox0:x1 - ox0] = False
        count = int(around.sum())
        if count < max(1, self.min_surround):
            return math.nan
        return float((around_d[around] < head_disparity * (1.0 - self.margin)).sum() / count)

    def _body_share(self, disparity: np.ndarray, box: np.ndarray, head_depth: float) -> float:
        """Share of the region below the box (half a box high) with features at most ``body_depth``
        behind the head.

        A head sits on a neck and shoulders; a speck of matching noise on the
        ceiling or a picture frame does not.
        """
        x0, y0, x1, y1 = (int(v) for v in box)
        w, h = x1 - x0, y1 - y0
        bx0, bx1 = max(0, x0 - w // 4), min(disparity.shape[1], x1 + w // 4)
        by1 = min(disparity.shape[0], y1 + h // 2)
        if by1 <= y1 or bx1 <= bx0:
            return 0.0
        below = disparity[y1:by1, bx0:bx1]
        rig = self.rig
        limit = rig.disparity_focal * rig.baseline / (head_depth + self.body_depth)
        return float((below >= limit).mean())

    def plausible(self, c: HeadCandidate) -> bool:
        """The tests a head must pass: whole, in the working space, of head size, filled, in front of
        its surroundings, on a body."""
        return (not c.cut and c.depth <= self.max_depth and c.size_sigma <= self.max_size_sigma
                and c.fill >= self.min_fill and c.crown >= self.min_crown
                and not (c.farther < self.min_farther) and c.body >= self.min_body)

    def candidates(self, dmap: DisparityMap) -> list[HeadCandidate]:
        """Head hypotheses of all masses large enough to hold one, top of the image first."""
        return list(self._scan(dmap, prune=False))

    def _scan(self, dmap: DisparityMap, prune: bool):
        """Yield head hypotheses; with ``prune``, only those that can still win.

        Pruned, the masses go nearest first and, once a plausible head is found,
        masses whose top lies beyond the depth tier of the nearest plausible head
        so far are skipped: they cannot be chosen.
        """
        disparity16 = self._feature_disparity16(dmap)
        n, labels, stats = self.masses(disparity16)
        disparity = disparity16.astype(np.float32) * np.float32(1.0 / 16.0)
        big, rough = self._worth_a_look(n, labels, stats, disparity)
        if prune:
            big = big[np.argsort(-rough, kind="stable")]
        else:
            # Scan from the top of the image down, as the paper scans the feature map.
            big = big[np.argsort(stats[big, cv2.CC_STAT_TOP], kind="stable")]
        region = _matched_region(dmap.valid)
        limit = math.inf
        for label in big:
            c = self.candidate(labels, stats, disparity, int(label), region, beyond=limit)
            if c is None:
                continue
            if prune and self.plausible(c):
                limit = min(limit, c.depth * (1.0 + self.depth_tier))
            yield c

    def detect(self, left_rgb: np.ndarray, dmap: DisparityMap) -> HeadDetection:
        """Find the head in one frame.

        Parameters
        ----------
        left_rgb : (H, W, 3) or (H, W) uint8
            Left image (only its size is used: the method works on disparity).
        dmap : DisparityMap
            Disparity of the pair in the left image, the rig's size.

        Returns
        -------
        HeadDetection
            ``found=False`` when no mass has a plausible head on top.
        """
        _check_inputs(left_rgb, dmap, self.rig, need_colour=False)
        heads = [c for c in self._scan(dmap, prune=True) if self.plausible(c)]
        if not heads:
            return HeadDetection.none(self.name)
        # The person in front occludes the rest of the room, so the nearest plausible head
        # is the user's; among heads about as near, the topmost (the paper's scan from the
        # top), which is the head rather than a shoulder of the same person.
        nearest = min(c.depth for c in heads)
        best = min((c for c in heads if c.depth <= nearest * (1.0 + self.depth_tier)), key=lambda c: c.box[1])
        mask = np.zeros(dmap.disparity.shape, bool)
        mask[best.pixels[:, 0], best.pixels[:, 1]] = True
        return HeadDetection(True, best.box, mask, float(best.depth), float(best.log_likelihood), self.name)


# --------------------------------------------------------------------------- skin colour (paper 1)


def _chroma_index(image: np.ndarray, bins: int, min_intensity: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat 2-D histogram bin of each pixel's rg chromaticity, and which pixels are bright enough to have one."""
    rgb = image.astype(np.float32)
    total = rgb.sum(axis=2)
    bright = total >= 3.0 * min_intensity
    scale = np.float32(bins) / np.maximum(total, 1.0)
    r = np.minimum((rgb[..., 0] * scale).astype(np.int32), bins - 1)
    g = np.minimum((rgb[..., 1] * scale).astype(np.int32), bins - 1)
    return r * bins + g, bright


def _normalised_histogram(index: np.ndarray, selected: np.ndarray, bins: int) -> np.ndarray:
    counts = np.bincount(index[selected], minlength=bins * bins).astype(np.float64)
    total = counts.sum()
    return (counts / total if total > 0 else counts).reshape(bins, bins)


@dataclass
class SkinColourModel:
    """Skin colour as the ratio of a skin to a non-skin colour histogram (paper 1, section 2.1.1).

    Colour space: rg chromaticity ``r = R / (R + G + B)``, ``g = G / (R + G + B)``,
    which drops the brightness that shading and exposure change; each axis in
    [0, 1] is cut into ``bins`` bins. Pixels darker than ``min_intensity`` (mean of
    R, G, B on 0-255) have no reliable chroma and are neither counted nor classified.

    Attributes
    ----------
    skin : (bins, bins) float64
        H+, the normalised histogram (sums to 1) of skin pixels; axis 0 is r, axis 1 is g.
    background : (bins, bins) float64
        H-, the normalised histogram of the rest of the image.
    bins : int
    min_intensity : float
    """

    skin: np.ndarray
    background: np.ndarray
    bins: int = 32
    min_intensity: float = 20.0
    _lookup: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        shape = (self.bins, self.bins)
        self.skin = np.asarray(self.skin, dtype=np.float64)
        self.background = np.asarray(self.background, dtype=np.float64)
        if self.skin.shape != shape or self.background.shape != shape:
            raise ValueError(f"skin {self.skin.shape} and background {self.background.shape} histograms "
                             f"must both be {shape} for bins={self.bins}")
        if (self.skin < 0).any() or (self.background < 0).any() or self.skin.sum() <= 0:
            raise ValueError("histograms must be non-negative and the skin histogram non-empty")
        # P(skin | colour) for equal priors: H+ / (H+ + H-); 0 for colours never seen.
        total = self.skin + self.background
        with np.errstate(invalid="ignore", divide="ignore"):
            lookup = np.where(total > 0, self.skin / total, 0.0)
        self._lookup = np.append(lookup.ravel(), 0.0).astype(np.float32)  # last entry: too dark

    @staticmethod
    def _check_image(image: np.ndarray) -> None:
        if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
                and image.shape[2] == 3):
            raise ValueError(f"skin colour needs an (H, W, 3) uint8 RGB image, got "
                             f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', type(image).__name__)}")

    @classmethod
    def from_masks(cls, image: np.ndarray, skin_mask: np.ndarray, background_mask: np.ndarray, *,
                   bins: int = 32, min_intensity: float = 20.0) -> "SkinColourModel":
        """Model from explicit skin and background pixel masks of ``image``."""
        cls._check_image(image)
        if bins < 2:
            raise ValueError(f"bins must be at least 2, not {bins!r}")
        index, bright = _chroma_index(image, bins, min_intensity)
        for name, m in (("skin", skin_mask), ("background", background_mask)):
            if np.shape(m) != image.shape[:2]:
                raise ValueError(f"{name} mask {np.shape(m)} does not fit the image {image.shape[:2]}")
        skin_sel = np.asarray(skin_mask, bool) & bright
        if not skin_sel.any():
            raise ValueError("the skin region has no pixel bright enough to have a colour")
        return cls(_normalised_histogram(index, skin_sel, bins),
                   _normalised_histogram(index, np.asarray(background_mask, bool) & bright, bins),
                   bins, min_intensity)

    @classmethod
    def from_face(cls, image: np.ndarray, face_box, *, bins: int = 32,
                  min_intensity: float = 20.0) -> "SkinColourModel":
        """Model initialised from a frontal face box (e.g. Viola-Jones), no manual step.

        H+ comes from the ellipse inscribed in the central part of the box (60 %
        of its width, 80 % of its height: cheeks, nose, forehead; not the hair or
        background in its corners); H- from everything outside the box grown to
        twice its size (which holds hair, ears and neck).
        """
        cls._check_image(image)
        x0, y0, x1, y1 = (float(v) for v in np.asarray(face_box).reshape(4))
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"face box {[x0, y0, x1, y1]} is empty")
        rows, cols = image.shape[:2]
        yy, xx = np.mgrid[0:rows, 0:cols]
        cx, cy = (x0 + x1 - 1) / 2.0, (y0 + y1 - 1) / 2.0
        ax, ay = 0.3 * (x1 - x0), 0.4 * (y1 - y0)
        skin = ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 <= 1.0
        w, h = x1 - x0, y1 - y0
        near = (xx >= x0 - w / 2) & (xx < x1 + w / 2) & (yy >= y0 - h / 2) & (yy < y1 + h / 2)
        return cls.from_masks(image, skin, ~near, bins=bins, min_intensity=min_intensity)

    def probability(self, image: np.ndarray) -> np.ndarray:
        """(H, W) float32 skin probability ``H+ / (H+ + H-)`` of each pixel's colour; 0 for dark pixels."""
        self._check_image(image)
        index, bright = _chroma_index(image, self.bins, self.min_intensity)
        index[~bright] = self.bins * self.bins
        return self._lookup[index]

    def updated(self, image: np.ndarray, mask: np.ndarray, rate: float,
                background: np.ndarray | None = None) -> "SkinColourModel":
        """A new model, each histogram blended ``(1 - rate) * old + rate * new``.

        Parameters
        ----------
        image : (H, W, 3) uint8
        mask : (H, W) bool
            Skin pixels of this frame (the detected face blob).
        rate : float
            Adaptation rate in [0, 1]: 0 keeps the model, 1 replaces it.
        background : (H, W) bool, optional
            Non-skin pixels; default ``~mask``.

        A histogram that has no pixel in this frame keeps its old value.
        """
        if not (0.0 <= rate <= 1.0):
            raise ValueError(f"adaptation rate must lie in [0, 1], not {rate!r}")
        self._check_image(image)
        mask = np.asarray(mask, bool)
        if mask.shape != image.shape[:2]:
            raise ValueError(f"skin mask {mask.shape} does not fit the image {image.shape[:2]}")
        background = ~mask if background is None else np.asarray(background, bool)
        index, bright = _chroma_index(image, self.bins, self.min_intensity)
        blended = []
        for old, selected in ((self.skin, mask & bright), (self.background, background & bright)):
            new = _normalised_histogram(index, selected, self.bins)
            blended.append(old if new.sum() == 0 else (1.0 - rate) * old + rate * new)
        return SkinColourModel(blended[0], blended[1], self.bins, self.min_intensity)


#: Skin blobs (face with neck and ears, at times blond hair) measured like head boxes, metres:
#: median and quartile spread of the blobs on Viola-Jones-initialised benchmark frames.
FACE_BLOB_MODEL = HeadSizeModel(width_mean=0.19, width_std=0.065, height_mean=0.28, height_std=0.09)
#: Viola-Jones boxes (brows to mouth) of a real face, metres.
HAAR_FACE_MODEL = HeadSizeModel(width_mean=0.14, width_std=0.03, height_mean=0.14, height_std=0.03)


@dataclass(frozen=True)
class SkinBlob:
    """One skin-coloured blob at a consistent stereo depth.

    Attributes
    ----------
    box : (4,) int32
        Bounding box of the depth-consistent blob pixels, ``x0, y0, x1, y1`` (exclusive).
    depth : float
        Median depth, metres.
    log_likelihood : float
        Of the box's real-world size under the blob (face) size model.
    size_sigma : float
        Mahalanobis distance of that size from the model's mean.
    probability : float
        Mean skin probability of the blob's pixels.
    pixels : (N, 2) intp
        Row, column of the depth-consistent blob pixels.
    """

    box: np.ndarray
    depth: float
    log_likelihood: float
    size_sigma: float
    probability: float
    pixels: np.ndarray


class SkinHeadDetector:
    """Head detection from an adaptive skin colour model and stereo depth (paper 1, section 2.1.1).

    Per frame: skin probability of every pixel -> skin mask (threshold) ->
    morphological filtering -> blobs, each cut to the pixels within
    ``depth_tolerance`` of its median stereo depth -> the blob whose real-world
    size best fits the face-blob model -> the head box: the head-size model's
    mean size at the blob's depth, centred on the blob, its top ``hair_share``
    of a head above the blob. The colour model is initialised from a
    Viola-Jones frontal face (only while there is no model: the cascade is
    slow) and adapted to every detection.

    Parameters
    ----------
    rig : StereoRig
    size_model : HeadSizeModel
        Real-world head box size; the box placed on the skin blob has its mean size.
    adaptation : float
        Rate at which the colour model follows each detection (0: never).
    blob_model : HeadSizeModel
        Real-world size of a skin (face) blob, for choosing the blob.
    face_model : HeadSizeModel
        Real-world size of a Viola-Jones face box, for rejecting implausible faces.
    max_size_sigma : float
        Blobs and faces further than this (Mahalanobis) from their model,
        widened by ``pixel_error``, are rejected.
    pixel_error : float
        Uncertainty of the measured blob and face edges, pixels.
    skin_threshold : float
        Skin probability above which a pixel is skin.
    depth_tolerance : float
        Relative disparity around a blob's median within which its pixels count.
    reinit_after : int
        Consecutive misses after which the colour model is dropped and the face
        detector runs again (0: never).
    haar_upscale : float
        The image is enlarged by this factor for the face detector, whose 24 px
        window is larger than a face 2 m away in a 320x240 image.
    haar_min_neighbours : int
        ``minNeighbors`` of ``detectMultiScale``.
    hair_share : float
        Share of the head box height above the top of the skin blob (hair, scalp).
    cascade_path : str, optional
        Viola-Jones cascade file; default OpenCV's ``haarcascade_frontalface_default.xml``.
    """

    name = "skin"

    def __init__(self, rig: StereoRig, *, size_model: HeadSizeModel = HeadSizeModel(), adaptation: float = 0.1,
                 blob_model: HeadSizeModel = FACE_BLOB_MODEL, face_model: HeadSizeModel = HAAR_FACE_MODEL,
                 max_size_sigma: float = 3.0, pixel_error: float = 2.0, skin_threshold: float = 0.7,
                 depth_tolerance: float = 0.1, reinit_after: int = 5, haar_upscale: float = 2.0,
                 haar_min_neighbours: int = 3, hair_share: float = 0.06, cascade_path: str | None = None):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        for name, model in (("size_model", size_model), ("blob_model", blob_model), ("face_model", face_model)):
            if not isinstance(model, HeadSizeModel):
                raise ValueError(f"{name} must be a HeadSizeModel, not {type(model).__name__}")
        for name, value in (("adaptation", adaptation), ("skin_threshold", skin_threshold),
                            ("hair_share", hair_share), ("depth_tolerance", depth_tolerance)):
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], not {value!r}")
        if not (max_size_sigma > 0):
            raise ValueError(f"max_size_sigma must be positive, not {max_size_sigma!r}")
        if not (pixel_error >= 0):
            raise ValueError(f"pixel_error must be >= 0, not {pixel_error!r}")
        if reinit_after < 0:
            raise ValueError(f"reinit_after must be >= 0, not {reinit_after!r}")
        if not (haar_upscale >= 1.0):
            raise ValueError(f"haar_upscale must be at least 1, not {haar_upscale!r}")
        if haar_min_neighbours < 0:
            raise ValueError(f"haar_min_neighbours must be >= 0, not {haar_min_neighbours!r}")
        self.rig = rig
        self.size_model = size_model
        self.adaptation = float(adaptation)
        self.blob_model = blob_model
        self.face_model = face_model
        self.max_size_sigma = float(max_size_sigma)
        self.pixel_error = float(pixel_error)
        self.skin_threshold = float(skin_threshold)
        self.depth_tolerance = float(depth_tolerance)
        self.reinit_after = int(reinit_after)
        self.haar_upscale = float(haar_upscale)
        self.haar_min_neighbours = int(haar_min_neighbours)
        self.hair_share = float(hair_share)
        path = cascade_path or cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
        self._cascade = cv2.CascadeClassifier(path)
        if self._cascade.empty():
            raise ValueError(f"cannot load the Viola-Jones face cascade {path!r}")
        #: The adapted colour model; None until a frontal face initialised it.
        self.model: SkinColourModel | None = None
        #: Consecutive frames without a head since the last detection.
        self.misses = 0

    def reset(self) -> None:
        """Forget the colour model (new sequence or new person)."""
        self.model = None
        self.misses = 0

    def _median_disparity(self, dmap: DisparityMap, region) -> float:
        values = dmap.disparity[region]
        return _median(values[values > 0])  # NaN compares False: dropped

    def find_face(self, left_rgb: np.ndarray, dmap: DisparityMap) -> np.ndarray | None:
        """The Viola-Jones frontal face ``x0, y0, x1, y1`` whose real size fits best, or None.

        The face's depth is the median disparity of the central half of its box.
        """
        _check_inputs(left_rgb, dmap, self.rig, need_colour=True)
        gray = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
        s = self.haar_upscale
        if s != 1.0:
            gray = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)
        faces = self._cascade.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=self.haar_min_neighbours,
                                               minSize=(24, 24))
        best, best_sigma = None, self.max_size_sigma
        for fx, fy, fw, fh in np.asarray(faces, dtype=np.float64).reshape(-1, 4) / s:
            box = _clip_box(fx, fy, fx + fw, fy + fh, self.rig.width, self.rig.height)
            qw, qh = (box[2] - box[0]) // 4, (box[3] - box[1]) // 4
            d = self._median_disparity(dmap, (slice(box[1] + qh, box[3] - qh), slice(box[0] + qw, box[2] - qw)))
            z = _disparity_to_depth(self.rig, d)
            if not math.isfinite(z):
                continue
            model = self.face_model.with_pixel_error(z, self.rig, self.pixel_error)
            sigma = model.distance(fw * z / self.rig.fx, fh * z / self.rig.fy)
            if sigma <= best_sigma:
                best, best_sigma = box, sigma
        return best

    def blobs(self, left_rgb: np.ndarray, dmap: DisparityMap, model: SkinColourModel | None = None) -> list[SkinBlob]:
        """Skin blobs of the frame under ``model`` (default: the detector's), largest first.

        Each blob is cut to its pixels within ``depth_tolerance`` of its median
        disparity (skin-coloured things at other depths are not the face), and
        measured there; blobs with too little disparity are dropped.
        """
        model = self.model if model is None else model
        if model is None:
            raise ValueError("no skin colour model yet: initialise one (find_face, SkinColourModel.from_face)")
        probability = model.probability(left_rgb)
        skin = cv2.compare(probability, self.skin_threshold, cv2.CMP_GT)
        # Morphological filtering: opening drops isolated skin-coloured pixels,
        # closing joins the face across eyes, brows and mouth.
        skin = cv2.morphologyEx(skin, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        skin = cv2.morphologyEx(skin, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(skin, connectivity=8)
        rig = self.rig
        found = []
        for label in 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA], kind="stable"):
            x, y, w, h, area = (int(v) for v in stats[label])
            if area < 12:
                break
            rows, cols = np.nonzero(labels[y:y + h, x:x + w] == label)
            d = dmap.disparity[y:y + h, x:x + w][rows, cols]
            has = d > 0  # NaN compares False
            if has.sum() < max(6, 0.2 * area):
                continue
            d_med = _median(d[has])
            keep = has & (np.abs(d - d_med) <= self.depth_tolerance * d_med)
            rows, cols = rows[keep], cols[keep]
            if rows.size < 6:
                continue
            z = _disparity_to_depth(rig, d_med)
            box = np.array([x + cols.min(), y + rows.min(), x + cols.max() + 1, y + rows.max() + 1], np.int32)
            width_m, height_m = (box[2] - box[0]) * z / rig.fx, (box[3] - box[1]) * z / rig.fy
            blob_model = self.blob_model.with_pixel_error(z, rig, self.pixel_error)
            found.append(SkinBlob(box, z, blob_model.log_likelihood(width_m, height_m),
                                  blob_model.distance(width_m, height_m),
                                  float(probability[y + rows, x + cols].mean()),
                                  np.stack([y + rows, x + cols], axis=1)))
        return found

    def head_box(self, blob: SkinBlob) -> np.ndarray:
        """The head box the face blob implies: the model's mean head size at the blob's depth,
        centred on the blob horizontally, its top ``hair_share`` of a head above the blob's top."""
        head_w, head_h = self.size_model.expected_pixels(blob.depth, self.rig)
        cx = (blob.box[0] + blob.box[2]) / 2.0
        y0 = blob.box[1] - self.hair_share * head_h
        return _clip_box(cx - head_w / 2, y0, cx + head_w / 2, y0 + head_h, self.rig.width, self.rig.height)

    def detect(self, left_rgb: np.ndarray, dmap: DisparityMap) -> HeadDetection:
        """Find the head in one frame; initialises (Viola-Jones) and adapts the colour model.

        Parameters
        ----------
        left_rgb : (H, W, 3) uint8
            Left image, RGB.
        dmap : DisparityMap
            Disparity of the pair in the left image (gives each blob's depth).

        Returns
        -------
        HeadDetection
            ``found=False`` while no face has initialised the colour model, or when
            no skin blob has a plausible real-world size.
        """
        _check_inputs(left_rgb, dmap, self.rig, need_colour=True)
        face = None
        if self.model is None:
            face = self.find_face(left_rgb, dmap)
            if face is None:
                return HeadDetection.none(self.name)
            self.model = SkinColourModel.from_face(left_rgb, face)
        result = self._detect_with_model(left_rgb, dmap, face)
        if result.found:
            self.misses = 0
            background = np.ones(result.mask.shape, bool)
            x0, y0, x1, y1 = result.box
            background[y0:y1, x0:x1] = False
            self.model = self.model.updated(left_rgb, result.mask, self.adaptation, background)
        else:
            self.misses += 1
            if face is not None or (self.reinit_after and self.misses >= self.reinit_after):
                self.reset()  # a model whose own face yields no blob is not worth keeping
        return result

    def _detect_with_model(self, left_rgb: np.ndarray, dmap: DisparityMap, face: np.ndarray | None) -> HeadDetection:
        """The head from the most plausible skin blob (on the initialising frame: one on the face)."""
        blobs = [b for b in self.blobs(left_rgb, dmap) if b.size_sigma <= self.max_size_sigma]
        if face is not None:
            blobs = [b for b in blobs if box_iou(b.box, face) > 0.0]
        if not blobs:
            return HeadDetection.none(self.name)
        # The most face-sized blob, trusting the surer skin colour more.
        best = max(blobs, key=lambda b: b.log_likelihood + math.log(max(b.probability, 1e-6)))
        mask = np.zeros(dmap.disparity.shape, bool)
        mask[best.pixels[:, 0], best.pixels[:, 1]] = True
        return HeadDetection(True, self.head_box(best), mask, float(best.depth), float(best.log_likelihood),
                             self.name)


# --------------------------------------------------------------------------- registry

DETECTORS = {"disparity": DisparityHeadDetector, "skin": SkinHeadDetector}
#: The method that measured better on portrait daylight (benchmarks/detection.py, default
#: StereoSettings): disparity finds ~100 % of the heads (IoU >= 0.5), skin ~15 %, since on
#: random-pose frames it must start from a frontal Viola-Jones face every time.
DEFAULT_DETECTOR = "disparity"


def make_detector(name: str, rig: StereoRig, **options):
    """A new detector of method ``name`` (a key of :data:`DETECTORS`) for ``rig``."""
    try:
        cls = DETECTORS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown head detection method {name!r}; choose one of {', '.join(DETECTORS)}") from None
    return cls(rig, **options)
