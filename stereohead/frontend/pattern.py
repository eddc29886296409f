"""Network input patterns from a head crop (Seemann et al. 2004, section 2.1.2).

A pattern is the head box of the left image and its stereo depth, scaled to
:data:`PATTERN_WIDTH` x :data:`PATTERN_HEIGHT` by area averaging, with two channels:

``depth``
    Falling linearly by 1 over :data:`HEAD_DEPTH_RANGE_M`, 1 at the anchor
    (:data:`ANCHORS`; by default :data:`MEDIAN_ANCHOR_OFFSET_M` in front of the head's
    median depth, so the nose tip sits near 0.75); 0 outside the head. The head's depth
    range is measured from the nose tip (the 2nd percentile of the head samples).
``gray``
    The gray value in [0, 1], histogram-equalised over the head pixels (histogram
    matching to a uniform distribution, the Heeger-Bergen variant the paper
    uses); 0 outside the head.

Scaling: each pattern pixel covers ``s x s`` samples of the image (the nearest
image pixel to each), ``s`` the smallest integer that makes the samples at most
one image pixel apart. A sample is *head* if it has a valid stereo depth within
the head's depth range; a pattern pixel is head if at least half its samples are,
and then holds the mean depth and gray of its head samples. Averaging, rather than
taking one image pixel per pattern pixel, keeps the hair's fine texture from
aliasing into the gray channel and averages the stereo noise of the depth channel
(on 320x240 renders of people at 2 m it lowered the new-user error of every input
kind by 1-2 degrees; see the README). The head pixels come from the same stereo
data at training and at run time, so the mask contour, which tells the networks a
lot about the pose, is the one the robot will see.

Layout: ``(channels, rows, columns) = (C, 32, 24)`` float32, channels in the order
of :data:`KINDS` (``depth`` first for ``depth+gray``); flattened (C-order) it is the
network's input vector of 768 or 1536 values.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from stereohead.frontend.aim import Aim

__all__ = [
    "PATTERN_HEIGHT", "PATTERN_WIDTH", "PATTERN_ASPECT", "PATTERN_SCALING", "CHANNELS", "KINDS",
    "HEAD_DEPTH_RANGE_M", "ANCHORS", "DEFAULT_ANCHOR", "MEDIAN_ANCHOR_OFFSET_M",
    "check_anchor", "check_kind", "pattern_box", "extract_pattern", "select_channels", "equalize_histogram",
]

PATTERN_HEIGHT = 32
PATTERN_WIDTH = 24
#: Width / height of the image region a pattern samples.
PATTERN_ASPECT = PATTERN_WIDTH / PATTERN_HEIGHT
#: Channels in storage order (pattern datasets keep both).
CHANNELS = ("depth", "gray")
#: Network input kinds and the channels each uses, in order.
KINDS = {"gray": ("gray",), "depth": ("depth",), "depth+gray": ("depth", "gray")}
#: How the box is scaled to the pattern (recorded by pattern datasets: patterns scaled
#: otherwise are other inputs).
PATTERN_SCALING = "area-mean of head samples"
#: Depth behind the nose tip that is still head (farther samples are background), and the
#: depth over which the depth channel falls from 1 to 0: the visible head surface spans ~0.15 m.
HEAD_DEPTH_RANGE_M = 0.25
#: Points more than this in front of the head's median depth are occluders or stereo
#: outliers, not head.
_NEAR_LIMIT_M = 0.25
#: Share of the nearest head samples ignored as stereo outliers when finding the nose tip.
_NOSE_PERCENTILE = 2.0
#: Where the depth channel is 1 (the anchor). ``median``: :data:`MEDIAN_ANCHOR_OFFSET_M` in
#: front of the median depth of the head samples (the default: the statistic least moved by
#: stereo noise); ``percentile``: the nose tip as the :data:`_NOSE_PERCENTILE` th percentile of
#: the head samples (the earlier default); ``nearest-cell``: the nearest 3x3-averaged head cell
#: of the pattern; ``fit``: the nearest value of a quadric fitted to the cells around it.
#: See docs/benchmarks.md, "Depth quality", for how each fares on stereo depth.
ANCHORS = ("median", "percentile", "nearest-cell", "fit")
DEFAULT_ANCHOR = "median"
#: The median head depth lies 2-9 cm behind the nose tip (exact depth, portrait renders), so
#: this offset puts the nose near 0.75 and never clips it at 1.
MEDIAN_ANCHOR_OFFSET_M = 0.10


def check_kind(kind: str) -> tuple[str, ...]:
    """The channels of input kind ``kind``; ValueError naming the choices if unknown."""
    try:
        return KINDS[kind]
    except (KeyError, TypeError):
        raise ValueError(f"unknown pattern kind {kind!r}; choose one of {', '.join(KINDS)}") from None


def check_anchor(anchor: str) -> str:
    """``anchor`` if it is one of :data:`ANCHORS`; ValueError naming the choices if not."""
    if anchor not in ANCHORS:
        raise ValueError(f"unknown depth anchor {anchor!r}; choose one of {', '.join(ANCHORS)}")
    return anchor


def pattern_box(box: np.ndarray) -> np.ndarray:
    """The box grown to the pattern's aspect ratio about its centre (float x0, y0, x1, y1).

    Growing (never shrinking) keeps the whole detected head in the pattern and its
    proportions undistorted.
    """
    x0, y0, x1, y1 = (float(v) for v in box)
    w, h = x1 - x0, y1 - y0
    if not (w > 0 and h > 0):
        raise ValueError(f"head box {list(box)} is empty")
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    if w / h < PATTERN_ASPECT:
        w = h * PATTERN_ASPECT
    else:
        h = w / PATTERN_ASPECT
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def _sample_grid(box: np.ndarray, shape: tuple[int, int], aim: "Aim | None" = None):
    """Nearest image pixel (row, column) of the ``s x s`` samples in every pattern pixel.

    Returns the sample rows and columns (broadcasting to (32 s, 24 s)), which samples
    lie inside the image ((32 s, 24 s) bool), the factor from each sample's depth to the
    pattern's (None: the image's own depth) and ``s``. With ``aim`` the samples are those
    of the aimed camera's view of the box (:class:`~stereohead.frontend.aim.Aim`).
    """
    x0, y0, x1, y1 = pattern_box(box if aim is None else aim.box(box))
    s = max(1, int(np.ceil((x1 - x0) / PATTERN_WIDTH - 1e-9)))
    xs = x0 + (np.arange(PATTERN_WIDTH * s) + 0.5) * (x1 - x0) / (PATTERN_WIDTH * s)
    ys = y0 + (np.arange(PATTERN_HEIGHT * s) + 0.5) * (y1 - y0) / (PATTERN_HEIGHT * s)
    if aim is None:
        rows, cols = np.floor(ys).astype(np.intp)[:, None], np.floor(xs).astype(np.intp)[None, :]
    else:  # the aimed camera's sample positions (pixel edges) through the homography to the image's pixels
        u, v = aim.to_image(*np.meshgrid(xs - 0.5, ys - 0.5))
        rows, cols = np.floor(v + 0.5).astype(np.intp), np.floor(u + 0.5).astype(np.intp)
    inside = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    rows, cols = np.clip(rows, 0, shape[0] - 1), np.clip(cols, 0, shape[1] - 1)
    scale = None if aim is None else aim.depth_scale(*np.broadcast_arrays(rows, cols))
    return rows, cols, inside, scale, s


def _pattern_sums(values: np.ndarray, s: int) -> np.ndarray:
    """Sum of the ``s x s`` samples of each pattern pixel: (32 s, 24 s) -> (32, 24)."""
    return values.reshape(PATTERN_HEIGHT, s, PATTERN_WIDTH, s).sum(axis=(1, 3))


def equalize_histogram(values: np.ndarray) -> np.ndarray:
    """Map values to [0, 1] so that their histogram becomes uniform (rank-based, ties averaged).

    Histogram matching to a uniform target in the manner of Heeger and Bergen: each
    value goes to the centre of its share of the cumulative distribution, so the
    result does not depend on the original brightness or contrast (any strictly
    increasing change of the input gives the same output).
    """
    values = np.asarray(values)
    if values.size == 0:
        return values.astype(np.float32)
    levels, inverse, counts = np.unique(values.ravel(), return_inverse=True, return_counts=True)
    below = np.cumsum(counts) - counts
    centre = (below + 0.5 * counts) / values.size
    return centre[inverse].reshape(values.shape).astype(np.float32)


def _smoothed_cells(mean_z: np.ndarray, head: np.ndarray) -> np.ndarray:
    """3x3 mean of each head cell whose whole 3x3 neighbourhood is head, +inf elsewhere."""
    padded = np.pad(np.where(head, mean_z, np.nan), 1, constant_values=np.nan)
    stack = np.stack([padded[i:i + head.shape[0], j:j + head.shape[1]] for i in range(3) for j in range(3)])
    full = np.isfinite(stack).all(axis=0)
    return np.where(full, np.where(full, stack, 0.0).mean(axis=0), np.inf)


def _fitted_nose(mean_z: np.ndarray, head: np.ndarray, radius: int = 3) -> float | None:
    """Nearest value of a quadric fitted to the head cells around the nearest 3x3-smoothed cell."""
    smooth = _smoothed_cells(mean_z, head)
    if not np.isfinite(smooth).any():
        return None
    r0, c0 = np.unravel_index(np.argmin(smooth), smooth.shape)
    rows = slice(max(r0 - radius, 0), min(r0 + radius + 1, head.shape[0]))
    cols = slice(max(c0 - radius, 0), min(c0 + radius + 1, head.shape[1]))
    rr, cc = np.mgrid[rows, cols]
    sel = head[rows, cols]
    if sel.sum() < 12:  # too few cells for six coefficients to be an average
        return float(smooth[r0, c0])
    u, v = (rr[sel] - r0).astype(float), (cc[sel] - c0).astype(float)
    design = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=1)
    coef, *_ = np.linalg.lstsq(design, mean_z[rows, cols][sel], rcond=None)
    return float((design @ coef).min())


def _depth_one(anchor: str, z: np.ndarray, head_samples: np.ndarray, z_nose: float,
               mean_z: np.ndarray, head: np.ndarray) -> float:
    """The depth that the depth channel maps to 1 (see :data:`ANCHORS`)."""
    if anchor == "median":
        return float(np.median(z[head_samples])) - MEDIAN_ANCHOR_OFFSET_M
    if anchor == "nearest-cell":
        smooth = _smoothed_cells(mean_z, head)
        return float(smooth.min()) if np.isfinite(smooth).any() else z_nose
    if anchor == "fit":
        found = _fitted_nose(mean_z, head)
        return z_nose if found is None else found
    return z_nose


def extract_pattern(image_rgb: np.ndarray, depth: np.ndarray, box: np.ndarray,
                    kind: str = "depth+gray", anchor: str = DEFAULT_ANCHOR, aim: "Aim | None" = None) -> np.ndarray:
    """The network input pattern of the head in ``box``.

    Parameters
    ----------
    image_rgb : (H, W, 3) uint8 or (H, W) uint8
        Left (reference) image, RGB or gray.
    depth : (H, W) float
        Left-camera depth in metres from the stereo matcher, NaN where unknown.
    box : (4,) array
        Head box ``x0, y0, x1, y1`` (exclusive end) in left-image pixels, from a
        detector or the ground truth. It is grown to the pattern's 3:4 aspect ratio;
        parts outside the image count as background.
    kind : {"gray", "depth", "depth+gray"}
    anchor : str
        Which depth the depth channel maps to 1, one of :data:`ANCHORS`. Patterns made
        with different anchors are different inputs: a net must see the one it was
        trained with.
    aim : Aim, optional
        Sample the head as a virtual camera aimed at it sees it (:mod:`stereohead.frontend.aim`):
        the image through the aim's homography, the depth as the aimed camera's z. None
        (default): the box as the camera sees it.

    Returns
    -------
    (C, 32, 24) float32
        Values in [0, 1]; all zero if the box holds no head depth.
    """
    channels = check_kind(kind)
    check_anchor(anchor)
    image = np.asarray(image_rgb)
    depth = np.asarray(depth)
    if image.ndim not in (2, 3) or image.shape[:2] != depth.shape:
        raise ValueError(f"image {image.shape} and depth {depth.shape} must be (H, W[, 3]) and (H, W)")
    rows, cols, inside, scale, s = _sample_grid(np.asarray(box), depth.shape, aim)
    z = np.where(inside, depth[rows, cols], np.nan).astype(np.float64)
    if scale is not None:
        z = z * scale
    out = np.zeros((len(channels), PATTERN_HEIGHT, PATTERN_WIDTH), np.float32)
    valid = np.isfinite(z) & (z > 0)
    h, w = z.shape
    centre = (slice(h // 4, 3 * h // 4), slice(w // 4, 3 * w // 4))
    if not valid[centre].any():
        return out
    z_head = np.median(z[centre][valid[centre]])
    near_enough = valid & (z > z_head - _NEAR_LIMIT_M)
    in_head_range = near_enough & (z < z_head + HEAD_DEPTH_RANGE_M)
    if not in_head_range.any():  # e.g. a box on far background, where depths are too large to tell apart
        return out
    z_nose = np.percentile(z[in_head_range], _NOSE_PERCENTILE)
    head_samples = near_enough & (z < z_nose + HEAD_DEPTH_RANGE_M)
    count = _pattern_sums(head_samples.astype(np.float64), s)
    head = count >= 0.5 * s * s
    count = np.maximum(count, 1.0)
    for c, name in enumerate(channels):
        if name == "depth":
            mean_z = _pattern_sums(np.where(head_samples, z, 0.0), s) / count
            z_one = _depth_one(anchor, z, head_samples, z_nose, mean_z, head)
            out[c][head] = np.clip(1.0 - (mean_z[head] - z_one) / HEAD_DEPTH_RANGE_M, 0.0, 1.0)
        else:
            pixels = image[rows, cols]
            gray = pixels if pixels.ndim == 2 else pixels @ np.array([0.299, 0.587, 0.114])
            mean_gray = _pattern_sums(np.where(head_samples, gray, 0.0), s) / count
            # Rounded to 1/16 gray level: equal means stay ties whatever the summation order.
            out[c][head] = equalize_histogram(np.round(mean_gray[head] * 16))
    return out


def select_channels(patterns: np.ndarray, kind: str, stored: tuple[str, ...] = CHANNELS) -> np.ndarray:
    """The channels of ``kind`` from patterns stored with channels ``stored`` (axis -3)."""
    wanted = check_kind(kind)
    missing = [c for c in wanted if c not in stored]
    if missing:
        raise ValueError(f"patterns with channels {stored} have no {', '.join(missing)} channel for kind {kind!r}")
    index = [stored.index(c) for c in wanted]
    patterns = np.asarray(patterns)
    if index == list(range(len(stored))):
        return patterns
    return patterns[..., index, :, :]
