"""The head hypothesis at the top of a disparity mass, and the measurements made on it (robot side).

:class:`HeadCandidate` is what :class:`~stereohead.frontend.detect.disparity.DisparityHeadDetector`
measures of each mass before its plausibility tests; the small functions here measure a mass's
columns and the depth relief of its pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["HeadCandidate", "plane_relief", "trimmed_extent", "dense_extent", "matched_region"]


def trimmed_extent(cols: np.ndarray, width: int, trim: float = 0.01) -> tuple[float, float]:
    """Columns ``[first, last + 1)`` spanned by ``cols`` (ints in [0, width)); (0, 0) if empty.

    A share ``trim`` of the columns is ignored on each side as strays.
    """
    if cols.size == 0:
        return 0.0, 0.0
    cumulative = np.cumsum(np.bincount(cols, minlength=width))
    first = float(np.searchsorted(cumulative, trim * cols.size, side="right"))
    last = float(np.searchsorted(cumulative, (1.0 - trim) * cols.size, side="left"))
    return first, last + 1.0


def dense_extent(cols: np.ndarray, width: int, share: float, gap: int) -> tuple[float, float]:
    """Columns ``[first, last + 1)`` of the run of dense columns around the densest one.

    ``cols`` are the columns (ints in [0, width)) of a mass's pixels in a band of
    rows; a column is dense when it holds at least ``share`` of the densest
    column's pixels, and dense columns at most ``gap`` apart form one run. A
    head fills most of its columns; a line of matching noise or an edge of the
    room that touches it at the same depth fills only a few rows of each, and is
    left out. (0, 0) if empty.
    """
    if cols.size == 0:
        return 0.0, 0.0
    counts = np.bincount(cols, minlength=width)
    peak = int(np.argmax(counts))
    dense = np.flatnonzero(counts >= max(share * counts[peak], 1.0))
    breaks = np.flatnonzero(np.diff(dense) > gap + 1)
    # The run holding the peak: the breaks before it and after it bound it (the peak is dense).
    run = int(np.searchsorted(dense[breaks + 1], peak, side="right"))  # breaks before the peak
    start = int(breaks[run - 1]) + 1 if run > 0 else 0
    end = int(breaks[run]) if run < breaks.size else dense.size - 1
    return float(dense[start]), float(dense[end] + 1)


def matched_region(valid: np.ndarray) -> tuple[int, int, int, int]:
    """Bounding box (x0, y0, x1, y1, exclusive) of the pixels with a disparity; the whole map if none.

    ``valid`` is nonzero where a pixel has one (a bool map, or an OpenCV 0/255 mask).
    """
    cols = np.flatnonzero(valid.any(axis=0))
    rows = np.flatnonzero(valid.any(axis=1))
    if cols.size == 0:
        return 0, 0, valid.shape[1], valid.shape[0]
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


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
        Share of the region below the box with disparities at least as near as the
        head (neck and shoulders, at most ``body_depth`` behind it); NaN when not measured
        or when the box ends at the image's bottom (see ``max_cut_crown``).
    cut : bool
        The box touches the left, top or right edge of the region the matcher
        covers (image border, or the band a search range leaves without
        disparity): the head may extend beyond it and cannot be measured.
    pixels : (N, 2) intp
        Row, column of the mass's pixels inside the box.
    relief : float
        Depth relief of the mass in the box about the plane that fits it best, metres
        (the spread between the 10th and 90th percentile of the residuals): a head is round,
        a board, a screen or a door is flat. NaN when not measured: the size or fill failed,
        or a head this far spans too few disparity steps of relief to tell.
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
    relief: float = math.nan




def plane_relief(pixels: np.ndarray, disparity: np.ndarray, head_disparity: float, depth: float) -> float:
    """Relief (m) of a mass's ``pixels`` (rows, columns) about their best-fitting disparity plane.

    A plane in disparity is a plane in space. Residuals of disparity ``r`` are depths
    ``depth * r / head_disparity``; the relief is the spread of their 10th to 90th percentile.
    """
    # A few hundred pixels fit a plane as well as all of them.
    pick = pixels[:: max(1, len(pixels) // 400)]
    rows, cols = pick[:, 0].astype(np.float64), pick[:, 1].astype(np.float64)
    values = disparity[pick[:, 0], pick[:, 1]].astype(np.float64)
    design = np.stack([cols - cols.mean(), rows - rows.mean(), np.ones_like(cols)], axis=1)
    coeffs, *_ = np.linalg.lstsq(design, values, rcond=None)
    lo, hi = np.percentile(values - design @ coeffs, [10, 90])
    return float(depth * (hi - lo) / head_disparity)
