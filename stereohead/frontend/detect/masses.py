"""The disparity detector's masses: the paper's feature map, split where the disparity jumps (robot side).

Jun, Park and Lee's "morphological feature" (eq. 1: disparities of confident matches), cleaned
by a neighbourhood noise filter and a 3x3 median, is labelled into connected masses, cut
where the disparity jumps (a head from the shelf behind it); a mass that a smooth ramp joins to
things farther back is looked at again layer by layer from its nearest part. Functions on
arrays, with the settings as arguments: :class:`~stereohead.frontend.detect.disparity.DisparityHeadDetector`
holds the settings and tests the head at each mass's top.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from stereohead.frontend.stereo import DisparityMap, morphological_feature

__all__ = ["valid_mask", "feature_disparity16", "split_masses", "near_layers", "near_share"]


def valid_mask(dmap: DisparityMap) -> np.ndarray:
    """The pixels with a disparity as an OpenCV mask (uint8, 255 where valid): what ``dmap.valid`` is.

    NaN, the matcher's "none", is the one value not equal to itself; one OpenCV pass, of a byte a pixel.
    """
    return cv2.compare(dmap.disparity, dmap.disparity, cv2.CMP_EQ)


def near_share(dmap: DisparityMap, disparity: float) -> float:
    """The share of the frame matched at ``disparity`` or more (nearer than its depth); NaN is never near."""
    return cv2.countNonZero(cv2.compare(dmap.disparity, disparity, cv2.CMP_GE)) / dmap.disparity.size


def feature_disparity16(dmap: DisparityMap, confidence_threshold: float, neighbour_window: int,
                        min_neighbours: float, valid: np.ndarray | None = None,
                        near: tuple[float, float] | None = None) -> np.ndarray:
    """The paper's filtered feature map: the median-filtered disparity of the kept feature pixels.

    Feature pixels (eq. 1: a disparity with matching confidence above ``confidence_threshold``)
    of which fewer than ``min_neighbours`` of the ``neighbour_window`` neighbourhood are features
    are noise and dropped. ``near = (threshold, disparity)``: pixels of at least that disparity
    (nearer than a depth) need only that confidence. In uint16 units of 1/16 px (the matcher's
    step), in which OpenCV filters fastest; 0: no feature. ``valid`` is :func:`valid_mask` of
    ``dmap`` where the caller has it already.
    """
    k = neighbour_window
    needed = math.ceil(min_neighbours * k * k - 1e-9)
    if 255 * k * k > np.iinfo(np.uint16).max:  # a 0/255 count would overflow: count 0/1 pixels
        feature = morphological_feature(dmap, confidence_threshold)
        if near is not None:
            with np.errstate(invalid="ignore"):  # NaN, no disparity, is never near
                feature |= morphological_feature(dmap, near[0]) & (dmap.disparity >= near[1])
        feature = feature.view(np.uint8)
        count = cv2.boxFilter(feature, cv2.CV_16U, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
        keep = cv2.bitwise_and(cv2.compare(count, needed, cv2.CMP_GE), feature)  # 0/1
    else:
        # Eq. 1 in OpenCV's 0/255 masks, each a single pass; the neighbour count is then in 255s.
        if valid is None:
            valid = valid_mask(dmap)
        feature = cv2.bitwise_and(cv2.compare(dmap.confidence, confidence_threshold, cv2.CMP_GT), valid)
        if near is not None:  # NaN compares false: no disparity is never near
            near_feature = cv2.bitwise_and(cv2.compare(dmap.confidence, near[0], cv2.CMP_GT),
                                           cv2.compare(dmap.disparity, near[1], cv2.CMP_GE))
            feature = cv2.bitwise_or(feature, near_feature)
        count = cv2.boxFilter(feature, cv2.CV_16U, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
        keep = cv2.bitwise_and(cv2.compare(count, 255 * needed, cv2.CMP_GE), feature)
    # Scaled to 1/16 px before the mask rather than after: the same values, in half the bytes.
    kept = np.zeros(feature.shape, np.uint16)
    cv2.copyTo(cv2.multiply(dmap.disparity, 16.0, dtype=cv2.CV_16U), keep, kept)  # NaN is never kept
    # The median of the paper's step 4 (3x3), applied to the map so that the depth of every
    # mass and the jumps between masses are free of single-pixel outliers.
    return cv2.medianBlur(kept, 3)


def split_masses(disparity: np.ndarray, jump: float, jump_window: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Connected feature masses, split where the disparity jumps: ``(count, labels, stats)``.

    ``disparity`` is the feature map (float32 px) or its uint16 1/16 px form
    (:func:`feature_disparity16`); a pixel whose disparity lies more than ``jump`` (relative)
    below the nearest within ``jump_window`` is cut. ``labels`` and ``stats`` as
    :func:`cv2.connectedComponentsWithStats` gives them (label 0: no feature).
    """
    d = disparity if disparity.dtype == np.uint16 else cv2.multiply(disparity, 16.0, dtype=cv2.CV_16U)
    k = np.ones((jump_window, jump_window), np.uint8)
    # A pixel much farther than the nearest feature within the window lies on the far side
    # of a depth edge, or on the ramp a matcher smears an edge into over a few pixels (which
    # would bridge a test between direct neighbours), so it is cut; the near side, the
    # head, keeps its full outline.
    nearest16 = cv2.dilate(d, k)
    # The step in uint16 (exact: the nearest is never below the pixel), then compared in float32
    # with the same product as ever; the threshold is built in place, one temporary fewer.
    below = cv2.subtract(nearest16, d).astype(np.float32)
    threshold = nearest16.astype(np.float32)
    np.multiply(threshold, np.float32(jump), out=threshold)
    step = cv2.compare(below, threshold, cv2.CMP_GT)
    mass = cv2.subtract(cv2.compare(d, 0, cv2.CMP_GT), step)
    mass = cv2.morphologyEx(mass, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # 8-connected, with OpenCV's fastest labelling for it (BBDT): labelling is the
    # costliest step of the detector.
    n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(mass, 8, cv2.CV_32S, cv2.CCL_BBDT)
    return n, labels, stats


def near_layers(labels: np.ndarray, stats: np.ndarray, disparity: np.ndarray, label: int, jump: float,
                min_mass: int, count: int = 3):
    """Yield the largest connected part of mass ``label``'s nearest layers, each as a new label.

    Layer k holds the mass's pixels within ``(1 - 2 jump) ** (k + 1)`` of its
    nearest disparity (98th percentile), so each holds the one before. Yields the
    new label, written into ``labels``, and ``stats`` with its row appended; stops
    when a layer is the whole mass or smaller than ``min_mass`` pixels.
    """
    x, y, w, h, area = (int(v) for v in stats[label])
    sub = labels[y:y + h, x:x + w] == label
    d = disparity[y:y + h, x:x + w]
    values = d[sub]
    k = int(0.98 * (values.size - 1))
    near = float(np.partition(values, k)[k])
    for step in range(1, count + 1):
        layer = (sub & (d >= near * (1.0 - 2.0 * jump) ** step)).view(np.uint8)
        size = cv2.countNonZero(layer)
        if size >= area or size < min_mass:
            return
        # Labelled within the layer's own bounding box: a near layer is a small part of a
        # mass that the floor joins to the room, and labelling costs by the pixels it looks at.
        # (Only the order of the labels can differ from a labelling of the whole box, and it
        # matters only between two largest parts of exactly one size.)
        lx, ly, lw, lh = cv2.boundingRect(layer)
        _, parts, part_stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            layer[ly:ly + lh, lx:lx + lw], 8, cv2.CV_32S, cv2.CCL_BBDT)  # as split_masses(): the fastest
        largest = 1 + int(np.argmax(part_stats[1:, cv2.CC_STAT_AREA]))
        new = stats.shape[0]
        labels[y + ly:y + ly + lh, x + lx:x + lx + lw][parts == largest] = new
        row = part_stats[largest].copy()
        row[cv2.CC_STAT_LEFT] += x + lx
        row[cv2.CC_STAT_TOP] += y + ly
        stats = np.vstack([stats, row[None, :].astype(stats.dtype)])
        yield new, stats
