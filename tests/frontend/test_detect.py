"""Head detection (stereohead.frontend.detect) on a synthetic stereo scene rendered with numpy.

The scene: a textured, skin-coloured, head-sized ellipsoid 1 m in front of the
left camera, on a neck and a torso box, in front of a textured wall 3 m away.
Both cameras are ray-cast from the same world, so the pair has a true disparity
and goes through the real matcher (stereohead.frontend.stereo.compute_disparity).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from stereohead.frontend.detect import DEFAULT_DETECTOR, DETECTORS, make_detector
from stereohead.frontend.detect.band import NEAR_DEPTH_M, NEAR_MASS_SHARE, NEARER_FACE_M
from stereohead.frontend.detect.base import (
    BAND_FAR_SLACK,
    BAND_NEAR_SLACK_M,
    HeadDetection,
    HeadSizeModel,
    box_iou,
    clip_box,
    head_distance,
    in_band,
)
from stereohead.frontend.detect.candidate import dense_extent
from stereohead.frontend.detect.disparity import DisparityHeadDetector
from stereohead.frontend.detect.skin import SkinHeadDetector
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.stereo import DisparityMap, StereoSettings, compute_disparity
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()
MODEL = HeadSizeModel()
HEAD_CENTRE = np.array([0.0, -0.05, 1.0])  # where the head_scene fixture puts the head, m


# --------------------------------------------------------------------------- shared pieces


def test_box_iou_geometry():
    a = np.array([10, 20, 30, 60])
    assert box_iou(a, a) == 1.0
    assert box_iou(a, [30, 20, 50, 60]) == 0.0          # touching edges (exclusive ends): disjoint
    assert box_iou([0, 0, 10, 10], [5, 0, 15, 10]) == pytest.approx(50 / 150)
    assert box_iou([0, 0, 10, 10], [0, 0, 5, 10]) == pytest.approx(0.5)
    assert box_iou([0, 0, 10, 10], [2, 3, 7, 8]) == box_iou([2, 3, 7, 8], [0, 0, 10, 10])
    assert box_iou(None, a) == 0.0 and box_iou(a, None) == 0.0
    assert box_iou([-1, -1, -1, -1], a) == 0.0          # an empty ground-truth box


def test_head_size_model_geometry():
    w_px, h_px = MODEL.expected_pixels(2.0, RIG)
    assert w_px == pytest.approx(RIG.fx * MODEL.width_mean / 2.0)
    assert h_px == pytest.approx(RIG.fy * MODEL.height_mean / 2.0)
    peak = MODEL.log_likelihood(MODEL.width_mean, MODEL.height_mean)
    assert peak > MODEL.log_likelihood(MODEL.width_mean * 1.2, MODEL.height_mean) > MODEL.log_likelihood(
        MODEL.width_mean * 2, MODEL.height_mean)
    assert MODEL.log_likelihood_at(3.0) == pytest.approx(peak - 4.5)
    assert MODEL.distance(MODEL.width_mean + 2 * MODEL.width_std, MODEL.height_mean) == pytest.approx(2.0)
    assert MODEL.log_likelihood(math.nan, 0.2) == -math.inf
    wide = MODEL.with_pixel_error(4.0, RIG, 2.0)
    assert wide.width_std == pytest.approx(math.hypot(MODEL.width_std, 2.0 * 4.0 / RIG.fx))
    with pytest.raises(ValueError, match="depth"):
        MODEL.expected_pixels(0.0, RIG)
    with pytest.raises(ValueError, match="width_std"):
        HeadSizeModel(width_std=0.0)


def test_head_detection_none():
    none = HeadDetection.none("disparity")
    assert not none.found and none.box is None and none.mask is None
    assert math.isnan(none.depth) and math.isnan(none.score) and none.method == "disparity"


# --------------------------------------------------------------------------- disparity


def test_disparity_detector_finds_the_synthetic_head(scene):
    det = DisparityHeadDetector(RIG).detect(scene["left"], scene["dmap"])
    assert det.found and det.method == "disparity"
    assert det.box.dtype == np.int32 and det.box.shape == (4,)
    assert box_iou(det.box, scene["box"]) >= 0.7
    assert abs(det.depth - scene["head_depth"]) <= 0.05 * scene["head_depth"]
    assert math.isfinite(det.score)
    # The mask holds head pixels inside the box, mostly true head pixels.
    x0, y0, x1, y1 = det.box
    assert det.mask.any() and not det.mask[:y0].any() and not det.mask[y1:].any()
    assert (det.mask & scene["mask"]).sum() >= 0.8 * det.mask.sum()


def test_disparity_detector_is_deterministic_and_stateless(scene):
    detector = DisparityHeadDetector(RIG)
    first = detector.detect(scene["left"], scene["dmap"])
    detector.reset()
    second = detector.detect(scene["left"], scene["dmap"])
    assert np.array_equal(first.box, second.box) and first.depth == second.depth
    # Works on a gray left image too: it only uses the disparity.
    gray = scene["left"].mean(axis=2).astype(np.uint8)
    assert np.array_equal(detector.detect(gray, scene["dmap"]).box, first.box)


def test_disparity_detector_sees_no_head_without_texture_or_disparity(scene):
    detector = DisparityHeadDetector(RIG)
    flat = np.full((RIG.height, RIG.width, 3), 128, np.uint8)
    assert not detector.detect(flat, compute_disparity(flat, flat)).found
    nothing = np.full((RIG.height, RIG.width), np.nan, np.float32)
    empty = DisparityMap(nothing, np.zeros_like(nothing))
    assert not detector.detect(scene["left"], empty).found
    # The scene's disparity without any confidence: no feature pixel (eq. 1), no head.
    untrusted = DisparityMap(scene["dmap"].disparity, np.zeros_like(scene["dmap"].confidence))
    assert not detector.detect(scene["left"], untrusted).found


def test_disparity_detector_finds_a_head_in_the_left_band(head_scene):
    # The robot scenario's heads are anywhere in the image, a fifth of them within the band of
    # num_disparities (64) columns at the left border, where OpenCV alone gives no disparity.
    # The head box here spans columns 28-94, its disparity is 26 px: the right camera sees it whole.
    centre = np.array([-0.34, -0.05, 1.0])
    seen = head_scene(centre=centre)  # StereoSettings' default matches the band
    assert seen["box"][0] < StereoSettings().num_disparities
    det = DisparityHeadDetector(RIG).detect(seen["left"], seen["dmap"])
    assert det.found and box_iou(det.box, seen["box"]) >= 0.7
    assert abs(det.depth - seen["head_depth"]) <= 0.05 * seen["head_depth"]
    # Without matching the band the head's left part has no disparity: it is cut, so not found.
    unseen = head_scene(centre=centre, match_border=False)
    assert not DisparityHeadDetector(RIG).detect(unseen["left"], unseen["dmap"]).found


def _silhouette_map(disparity_px: float, scale: float = 1.0) -> DisparityMap:
    """A head-sized-in-pixels ellipse on a torso, at one disparity, before a wall at 3.5 m."""
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    wall = float(RIG.depth_to_disparity(3.5))
    d = np.full(u.shape, wall, np.float32)
    a, b = 16 * scale, 20 * scale  # the pixel size of a mean head 2 m away
    cx, cy = 180.0, 90.0
    head = ((u - cx) / a) ** 2 + ((v - cy) / b) ** 2 <= 1.0
    torso = (np.abs(u - cx) <= 2.2 * a) & (v >= cy + 1.1 * b)
    d[head | torso] = disparity_px
    return DisparityMap(d, np.ones_like(d))


def test_disparity_detector_finds_a_head_whose_mass_reaches_a_farther_top():
    # A seated person: head on a torso that stands on the floor, whose smooth depth ramp runs
    # back to a shelf 4.5 m away. It is all one mass, and its top is the shelf's top (too wide,
    # too far for a head); the head is the top of the mass's nearest layer.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    head_d, wall_d = float(RIG.depth_to_disparity(2.0)), float(RIG.depth_to_disparity(4.5))
    a, b, cx, cy = 16.0, 20.0, 180.0, 100.0  # the pixel size of a mean head 2 m away
    d = np.zeros(u.shape, np.float32)
    floor = v >= 170
    d[floor] = wall_d + (head_d - wall_d) * (v[floor] - 170) / (RIG.height - 1 - 170)
    d[(u >= 40) & (u < 110) & (v >= 40) & (v < 172)] = wall_d  # the shelf, standing on the floor
    head = ((u - cx) / a) ** 2 + ((v - cy) / b) ** 2 <= 1.0
    d[head | ((np.abs(u - cx) <= 2.2 * a) & (v >= cy + 0.9 * b))] = head_d
    dmap = DisparityMap(np.where(d > 0, d, np.nan).astype(np.float32), (d > 0).astype(np.float32))
    detector = DisparityHeadDetector(RIG)
    n, _, _ = detector.masses(detector.feature_disparity(dmap))
    assert n == 2  # background and one mass
    det = detector.detect(np.zeros((RIG.height, RIG.width), np.uint8), dmap)
    assert det.found and box_iou(det.box, [cx - a, cy - b, cx + a + 1, cy + b + 1]) >= 0.8
    assert det.depth == pytest.approx(2.0, rel=0.03)


def _person_map(parts: list[tuple[np.ndarray, float]]) -> DisparityMap:
    """Disparity of regions (mask, depth in metres) painted in order before a wall at 4 m."""
    d = np.full((RIG.height, RIG.width), float(RIG.depth_to_disparity(4.0)), np.float32)
    for mask, depth in parts:
        d[mask] = np.asarray(RIG.depth_to_disparity(depth), np.float32)[mask] if np.ndim(depth) else (
            RIG.depth_to_disparity(depth))
    return DisparityMap(d, np.ones_like(d))


def _ellipse(cx: float, cy: float, depth: float) -> np.ndarray:
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    a, b = 16.0 * 2.0 / depth, 20.0 * 2.0 / depth  # a mean head's pixel size at that depth
    return ((u - cx) / a) ** 2 + ((v - cy) / b) ** 2 <= 1.0


def test_disparity_detector_prefers_the_head_to_a_hand_held_out_in_front():
    # A person at 2 m holds a hand 0.45 m in front of the body, below and beside the head,
    # over an arm at the hand's depth: the hand passes as a head and is the nearest. The
    # head, on top of the person, is still the one.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    cx, cy = 180.0, 80.0
    head, torso = _ellipse(cx, cy, 2.0), (np.abs(u - cx) <= 35) & (v >= cy + 22)
    hand, arm = _ellipse(120.0, 150.0, 1.55), (np.abs(u - 120.0) <= 14) & (v >= 170)
    dmap = _person_map([(head | torso, 2.0), (hand | arm, 1.55)])
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    truth = [cx - 16, cy - 20, cx + 17, cy + 21]
    det = DisparityHeadDetector(RIG).detect(frame, dmap)
    assert det.found and box_iou(det.box, truth) >= 0.7 and det.depth == pytest.approx(2.0, rel=0.03)
    # Without the reach of a hand, the nearest plausible head wins: the hand.
    near = DisparityHeadDetector(RIG, reach=0.0).detect(frame, dmap)
    assert near.found and near.depth == pytest.approx(1.55, rel=0.03)


def test_disparity_detector_finds_the_head_behind_the_knees_of_a_seated_person():
    # Seated: the thighs run from the torso (2 m) towards the camera, the knees at the bottom of
    # the image 1.6 m away, where the floor is as near; the floor ramps back to a shelf 4.5 m
    # away. It is all one mass whose top is the shelf's, and whose nearest layer is the knees
    # and the floor in front of them; the head is the top of the nearest two layers together.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    disp = RIG.depth_to_disparity
    cx, cy = 180.0, 70.0
    d = np.zeros(u.shape, np.float32)
    floor = v >= 170
    t = (v[floor] - 170) / (RIG.height - 1 - 170)
    d[floor] = disp(4.5) + (disp(1.6) - disp(4.5)) * t
    d[(u >= 40) & (u < 110) & (v >= 40) & (v < 172)] = disp(4.5)  # the shelf, standing on the floor
    thighs = floor & (np.abs(u - cx) <= 38)
    d[thighs] = disp(2.0 - 0.4 * (v[thighs] - 170) / (RIG.height - 1 - 170))
    d[_ellipse(cx, cy, 2.0) | ((np.abs(u - cx) <= 35) & (v >= cy + 20) & (v < 170))] = disp(2.0)
    dmap = DisparityMap(np.where(d > 0, d, np.nan).astype(np.float32), (d > 0).astype(np.float32))
    detector = DisparityHeadDetector(RIG)
    n, _, _ = detector.masses(detector.feature_disparity(dmap))
    assert n == 2  # no feature (label 0) and one mass
    det = detector.detect(np.zeros((RIG.height, RIG.width), np.uint8), dmap)
    assert det.found and box_iou(det.box, [cx - 16, cy - 20, cx + 17, cy + 21]) >= 0.7


def test_disparity_detector_finds_a_person_standing_on_a_floor_that_runs_to_far_walls():
    # A person 3 m away stands on the floor, which runs back to the walls, 6 m away: one mass
    # whose mean depth lies beyond a working space of 3.4 m, though the person is inside it.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    disp = RIG.depth_to_disparity
    horizon = -60.0  # the floor plane's disparity is k (v - horizon)
    k = disp(2.2) / (RIG.height - 1 - horizon)
    d = np.maximum(k * (v - horizon), disp(6.0)).astype(np.float32)  # floor, then the walls
    feet = horizon + disp(3.0) / k  # the row where the floor is 3 m away
    cx, cy = 180.0, 60.0
    person = _ellipse(cx, cy, 3.0) | ((np.abs(u - cx) <= 22) & (v >= cy + 13) & (v <= feet))
    d[person] = disp(3.0)
    dmap = DisparityMap(d, np.ones_like(d))
    detector = DisparityHeadDetector(RIG, max_depth=3.4)
    n, labels, _ = detector.masses(detector.feature_disparity(dmap))
    mass = labels[int(cy), int(cx)]
    assert n == 2 and mass == 1 and np.mean(d[labels == mass]) < disp(3.4)  # one mass, on average too far
    det = detector.detect(np.zeros((RIG.height, RIG.width), np.uint8), dmap)
    a, b = 16.0 * 2.0 / 3.0, 20.0 * 2.0 / 3.0
    assert det.found and box_iou(det.box, [cx - a, cy - b, cx + a + 1, cy + b + 1]) >= 0.6
    assert det.depth == pytest.approx(3.0, rel=0.03)


def test_head_distance_is_depth_along_the_ray_through_the_box():
    on_axis = [RIG.cx - 10, RIG.cy - 12, RIG.cx + 10, RIG.cy + 12]
    assert head_distance(2.0, on_axis, RIG) == pytest.approx(2.0)
    # a box centred 30 deg right of the axis: the head is 1 / cos(30 deg) farther than deep
    u = RIG.cx + RIG.fx * math.tan(math.radians(30))
    assert head_distance(2.0, [u - 10, RIG.cy - 12, u + 10, RIG.cy + 12], RIG) == pytest.approx(
        2.0 / math.cos(math.radians(30)))


def test_in_band_allows_the_surface_before_the_head_centre_and_nothing_else():
    band = (0.4, 1.5)
    assert in_band(0.4 - BAND_NEAR_SLACK_M + 1e-6, band) and not in_band(0.4 - BAND_NEAR_SLACK_M - 1e-6, band)
    assert in_band(1.5 * (1 + BAND_FAR_SLACK) - 1e-6, band) and not in_band(1.5 * (1 + BAND_FAR_SLACK) + 1e-6, band)
    assert not in_band(3.3, band) and not in_band(math.nan, band)
    assert in_band(30.0, None) and not in_band(math.nan, None)


def test_disparity_detector_returns_no_head_outside_the_band_given():
    # A person 2 m away, the head plain in the disparity: found without a band and in a band
    # that holds it; a desk band (0.4-1.2 m) never returns it, nor anything else here.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    cx, cy = 180.0, 80.0
    dmap = _person_map([(_ellipse(cx, cy, 2.0) | ((np.abs(u - cx) <= 35) & (v >= cy + 22)), 2.0)])
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    assert DisparityHeadDetector(RIG).detect(frame, dmap).found
    assert DisparityHeadDetector(RIG, band=(1.5, 2.5)).detect(frame, dmap).found
    assert not DisparityHeadDetector(RIG, band=(0.4, 1.2)).detect(frame, dmap).found
    # the band a user gives reaches the detector through the front end
    assert FrontEnd(RIG, distance=(0.4, 1.2)).detector.band == (0.4, 1.2)
    assert DisparityHeadDetector.band_options((0.4, 1.2))["band"] == (0.4, 1.2)
    with pytest.raises(ValueError, match="distance band 2.0:1.0: need lo:hi"):
        DisparityHeadDetector(RIG, band=(2.0, 1.0))
    with pytest.raises(ValueError, match="distance band near: need lo:hi"):
        DisparityHeadDetector(RIG, band="near")


def _near_map(surface: str, wall_depth: float = 1.6) -> tuple[DisparityMap, list[float]]:
    """A head-sized thing 0.6 m away on an arm below it, before a wall, and its true box.

    ``surface``: ``head`` (an ellipsoid 0.2 m deep) or ``board`` (flat, tilted, as a tablet held up).
    """
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float64)
    z0, cx, cy = 0.6, 160.0, 80.0
    a, b = RIG.fx * MODEL.width_mean / 2 / z0, RIG.fy * MODEL.height_mean / 2 / z0
    depth = np.full(u.shape, wall_depth)
    r2 = ((u - cx) / a) ** 2 + ((v - cy) / b) ** 2
    if surface == "head":
        thing = r2 <= 1.0
        depth[thing] = z0 - 0.1 * np.sqrt(1.0 - r2[thing])
    else:
        thing = (np.abs(u - cx) <= a) & (np.abs(v - cy) <= b)
        depth[thing] = z0 + 0.0006 * (u[thing] - cx)  # turned about 10 deg
    below = (np.abs(u - cx) <= 0.6 * a) & (v > cy + b)
    depth[below] = z0 + 0.05
    d = (RIG.disparity_focal * RIG.baseline / depth).astype(np.float32)
    return DisparityMap(d, np.ones_like(d)), [cx - a, cy - b, cx + a + 1, cy + b + 1]


def test_disparity_detector_rejects_a_flat_board_of_head_size_held_near():
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    head, truth = _near_map("head")
    det = DisparityHeadDetector(RIG).detect(frame, head)
    assert det.found and box_iou(det.box, truth) >= 0.6
    board, _ = _near_map("board")
    detector = DisparityHeadDetector(RIG)
    candidates = [c for c in detector.candidates(board) if box_iou(c.box, truth) >= 0.6]
    assert candidates and all(c.relief < detector.min_relief for c in candidates)
    assert not detector.detect(frame, board).found
    # it is the relief, and nothing else, that tells the board from a head
    assert DisparityHeadDetector(RIG, min_relief=0.0).detect(frame, board).found


def test_disparity_detector_finds_a_head_beside_something_nearer():
    # A head 0.6 m away before a wall 0.8 m behind it, a board held up beside it nearer still,
    # reaching above it: what is nearer hides the background, and tells nothing against the head.
    dmap, truth = _near_map("head", wall_depth=1.4)
    v, u = np.mgrid[0:RIG.height, 0:RIG.width]
    x0, y0, x1, _ = truth
    # an L of board: all of the head's left, and the band above it, so that most of the
    # surroundings the detector looks at are nearer than the head
    board = (((u >= x0 - 70) & (u < x0 - 4) & (v < 150))
             | ((u >= x0 - 70) & (u < x1 + 10) & (v < y0 - 4)))
    d = dmap.disparity.copy()
    d[board] = RIG.disparity_focal * RIG.baseline / 0.45
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    det = DisparityHeadDetector(RIG).detect(frame, DisparityMap(d, dmap.confidence))
    assert det.found and box_iou(det.box, truth) >= 0.6


def test_disparity_detector_keeps_the_nearest_head_over_one_about_as_near_beside_it():
    # A standing person 2.5 m away, and the top of a cupboard across the room, 2.7 m away,
    # higher in the image, of head size and on a body of its own: the nearest is the head.
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    person = _ellipse(120.0, 90.0, 2.5) | ((np.abs(u - 120.0) <= 28) & (v >= 90.0 + 17))
    cupboard = _ellipse(260.0, 40.0, 2.7) | ((np.abs(u - 260.0) <= 26) & (v >= 40.0 + 16))
    dmap = _person_map([(cupboard, 2.7), (person, 2.5)])
    det = DisparityHeadDetector(RIG).detect(np.zeros((RIG.height, RIG.width), np.uint8), dmap)
    assert det.found and det.depth == pytest.approx(2.5, rel=0.03)
    assert abs((det.box[0] + det.box[2]) / 2 - 120.0) < 10


def test_disparity_detector_rejects_implausible_sizes(scene, head_scene):
    detector = DisparityHeadDetector(RIG)
    two_metres = float(RIG.depth_to_disparity(2.0))
    assert detector.detect(scene["left"], _silhouette_map(two_metres)).found
    # The same pixels 0.6 m away would be a 7 cm head: rejected.
    assert not detector.detect(scene["left"], _silhouette_map(float(RIG.depth_to_disparity(0.6)))).found
    # A wall-sized near object: the synthetic head blown up 3 times (0.66 x 0.81 m) 1 m away.
    big = head_scene(head_scale=3.0)
    det = detector.detect(big["left"], big["dmap"])
    assert not det.found or box_iou(det.box, big["box"]) < 0.3


def test_disparity_detector_is_fast(scene):
    import cv2

    detector = DisparityHeadDetector(RIG)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        detector.detect(scene["left"], scene["dmap"])
        times = []
        for _ in range(15):
            t0 = time.thread_time()
            detector.detect(scene["left"], scene["dmap"])
            times.append(time.thread_time() - t0)
    finally:
        cv2.setNumThreads(threads)
    # Not the detection-time target (docs/benchmarks.md measures that on whole frames): a bound
    # with room for a loaded test machine that still catches a per-pixel Python loop.
    assert np.median(times) < 0.015


def _plain_feature_disparity(detector: DisparityHeadDetector, dmap: DisparityMap) -> np.ndarray:
    """Eq. 1, the noise filter and the median as the paper states them, in float32 pixels."""
    import cv2

    threshold = np.full(dmap.disparity.shape, detector.confidence_threshold)
    if detector.near_confidence_threshold is not None:  # nearer than NEAR_DEPTH_M: the near threshold
        near_disparity = detector.rig.disparity_focal * detector.rig.baseline / NEAR_DEPTH_M
        threshold[np.nan_to_num(dmap.disparity) >= near_disparity] = detector.near_confidence_threshold
    feature = (dmap.confidence > threshold) & ~np.isnan(dmap.disparity)
    k = detector.neighbour_window
    padded = np.pad(feature, k // 2).astype(np.int32)
    window = np.lib.stride_tricks.sliding_window_view(padded, (k, k))
    keep = feature & (window.sum(axis=(2, 3)) >= math.ceil(detector.min_neighbours * k * k - 1e-9))
    kept = np.where(keep, np.nan_to_num(dmap.disparity) * 16.0, 0.0)
    return cv2.medianBlur(np.rint(kept).astype(np.uint16), 3).astype(np.float32) / 16.0


@pytest.mark.parametrize("window", [5, 17])  # 17: a neighbourhood whose count of 0/255 masks would overflow
@pytest.mark.parametrize("near", [None, 0.3])
def test_feature_disparity_is_the_papers_filtered_feature_map(window, near):
    rng = np.random.default_rng(3)
    rig = StereoRig.from_lens(width=80, height=60)
    near_disparity = rig.disparity_focal * rig.baseline / NEAR_DEPTH_M
    # disparities either side of the near threshold's depth
    disparity = np.round(rng.uniform(0.2, 3.0, (60, 80)) * near_disparity * 16.0).astype(np.float32) / 16.0
    disparity[rng.random(disparity.shape) < 0.3] = np.nan
    confidence = rng.random(disparity.shape).astype(np.float32)
    dmap = DisparityMap(disparity, confidence)
    detector = DisparityHeadDetector(rig, neighbour_window=window, min_neighbours=0.3, near_confidence_threshold=near)
    got = detector.feature_disparity(dmap)
    np.testing.assert_array_equal(got, _plain_feature_disparity(detector, dmap))
    if near is not None:  # the near threshold for all that is near, the plain one for all that is far
        options = {"neighbour_window": window, "min_neighbours": 0.3}
        for scale, threshold in ((0.9, 0.5), (1.1, near)):
            moved = DisparityMap(np.minimum(disparity, near_disparity) * scale if scale < 1
                                 else np.maximum(disparity, near_disparity) * scale, confidence)
            np.testing.assert_array_equal(
                DisparityHeadDetector(rig, near_confidence_threshold=near, **options).feature_disparity(moved),
                DisparityHeadDetector(rig, confidence_threshold=threshold, **options).feature_disparity(moved))


def test_dense_extent_is_the_run_of_dense_columns_about_the_peak():
    rng = np.random.default_rng(5)
    for _ in range(300):
        width = int(rng.integers(1, 60))
        cols = np.clip(rng.normal(width / 2, 1 + width * rng.random(), int(rng.integers(1, 200))), 0, width - 1)
        cols = cols.astype(np.intp)
        share, gap = float(rng.random()), int(rng.integers(0, 5))
        counts = np.bincount(cols, minlength=width)
        peak = int(np.argmax(counts))
        dense = counts >= max(share * counts[peak], 1.0)
        first = last = peak  # walk out from the peak over gaps of at most ``gap`` sparse columns
        while any(dense[first - j] for j in range(1, gap + 2) if first - j >= 0):
            first = max(first - j for j in range(1, gap + 2) if first - j >= 0 and dense[first - j])
        while any(dense[last + j] for j in range(1, gap + 2) if last + j < width):
            last = min(last + j for j in range(1, gap + 2) if last + j < width and dense[last + j])
        assert dense_extent(cols, width, share, gap) == (float(first), float(last + 1))
    assert dense_extent(np.array([], np.intp), 10, 0.2, 1) == (0.0, 0.0)


def test_clip_box_rounds_and_clips_to_the_image():
    box = clip_box(-3.4, 2.5, 700.6, 3.5, 640, 480)
    assert box.dtype == np.int32 and box.tolist() == [0, 2, 640, 4]  # round half to even, as round()
    assert clip_box(np.float64(10.6), np.float64(-1.0), np.float64(20.2), np.float64(500.0), 640, 480).tolist() \
        == [11, 0, 20, 480]


def test_detectors_reject_bad_input(scene):
    detector = DisparityHeadDetector(RIG)
    with pytest.raises(ValueError, match="differ in size"):
        detector.detect(scene["left"][:100], scene["dmap"])
    with pytest.raises(ValueError, match="uint8"):
        detector.detect(scene["left"].astype(np.float32), scene["dmap"])
    small_rig = StereoRig.from_lens(160, 120)
    with pytest.raises(ValueError, match="calibration"):
        DisparityHeadDetector(small_rig).detect(scene["left"], scene["dmap"])
    with pytest.raises(ValueError, match="RGB"):
        SkinHeadDetector(RIG).detect(scene["left"][..., 0].copy(), scene["dmap"])
    with pytest.raises(ValueError, match="jump_window"):
        DisparityHeadDetector(RIG, jump_window=4)
    with pytest.raises(ValueError, match="confidence_threshold"):
        DisparityHeadDetector(RIG, confidence_threshold=1.5)


# --------------------------------------------------------------------------- registry


def test_make_detector_and_registry():
    assert set(DETECTORS) == {"disparity", "skin", "net"} and DEFAULT_DETECTOR in DETECTORS
    assert isinstance(make_detector("disparity", RIG), DisparityHeadDetector)
    skin = make_detector("skin", RIG, adaptation=0.2)
    assert isinstance(skin, SkinHeadDetector) and skin.adaptation == 0.2
    with pytest.raises(ValueError, match=r"'haar'.*disparity, skin, net"):
        make_detector("haar", RIG)
    with pytest.raises(TypeError):
        make_detector("disparity", RIG, no_such_option=1)


# --------------------------------------------------------------------------- rendered heads

# Small but real: Mitsuba renders of the parametric heads in their rooms (test-detail meshes,
# 4 samples per pixel), matched by the default StereoSettings like the estimator's pairs.
RENDERED = dict(spp=4, head_detail="test", lux=[230.0, 110.0], identities=[80, 100], shard_size=8)


def _rendered(tmp_path_factory, name: str, **settings):
    from stereohead.data.renders import open_dataset
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    out = tmp_path_factory.mktemp(name) / "ds"
    render_dataset(load_config(out=str(out), **RENDERED, **settings), progress=False)
    return open_dataset(out)


def _detected(ds) -> list[float]:
    """IoU with the true head box of each sample's detection (0 when no head was found)."""
    detector = DisparityHeadDetector(ds.rig)
    ious = []
    for i in range(len(ds)):
        s = ds[i]
        det = detector.detect(s.left, compute_disparity(s.left, s.right, orientation=ds.rig.orientation))
        ious.append(box_iou(det.box, s.head_box) if det.found else 0.0)
    return ious


@pytest.mark.mitsuba
def test_disparity_detector_on_rendered_portraits(tmp_path_factory, mi):
    ds = _rendered(tmp_path_factory, "portrait", n=6, scenario=["portrait"], resolution="320x240", seed=5)
    ious = _detected(ds)
    assert sum(iou >= 0.5 for iou in ious) >= 5, ious


@pytest.mark.mitsuba
def test_disparity_detector_on_rendered_robot_scenario(tmp_path_factory, mi):
    # Standing people 2.5-4.5 m away, anywhere in a 640x480 image (some near the left border).
    ds = _rendered(tmp_path_factory, "robot", n=6, scenario=["robot"], resolution="640x480", seed=6)
    ious = _detected(ds)
    assert sum(iou >= 0.5 for iou in ious) >= 5, ious
    # Sample 3's head starts 39 px from the left border, inside the band of 64 columns that
    # has no disparity unless it is matched (the detector missed it before it was).
    band = [i for i in range(len(ds)) if ds[i].head_box[0] < StereoSettings().num_disparities]
    assert band and all(ious[i] >= 0.5 for i in band), (band, ious)


# --------------------------------------------------------------------------- someone in front


def _far_head_behind(near_share: float) -> DisparityMap:
    """A person 2.5 m away, the head plain in the disparity, and a flat thing 0.6 m away on the left.

    The flat thing (no head: a board, a shoulder) covers ``near_share`` of the frame.
    """
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    cx, cy = 0.75 * RIG.width, 60.0
    person = _ellipse(cx, cy, 2.5) | ((np.abs(u - cx) <= 28) & (v >= cy + 17))
    width = RIG.width // 2
    near = (u < width) & (v >= RIG.height - near_share * RIG.height * RIG.width / width)
    return _person_map([(person, 2.5), (near, 0.6)])


def test_a_far_head_behind_someone_within_reach_is_the_room_unless_their_face_is_seen(monkeypatch):
    from stereohead.frontend.detect.face import FaceHead

    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    crowded, sparse = _far_head_behind(0.3), _far_head_behind(0.08)
    assert np.mean(crowded.disparity >= RIG.disparity_focal * RIG.baseline / NEAR_DEPTH_M) >= NEAR_MASS_SHARE
    # a band that does not reach near, or no band: the far head stands
    assert DisparityHeadDetector(RIG, band=(1.5, 4.5), face_cue=False).detect(frame, crowded).found
    assert DisparityHeadDetector(RIG, face_cue=False).detect(frame, crowded).found
    # a band that reaches near: someone fills the frame in front, so the far head is what stands behind them
    assert not DisparityHeadDetector(RIG, band=(0.4, 4.5), face_cue=False).detect(frame, crowded).found
    # something near but small leaves the far head alone
    assert DisparityHeadDetector(RIG, band=(0.4, 4.5), face_cue=False).detect(frame, sparse).found
    # a face seen well in front of the far head (BlazeFace alone, nearer than the head by NEARER_FACE_M) wins
    detector = DisparityHeadDetector(RIG, band=(0.4, 4.5), face_finder="blazeface")
    asked = []
    face_box, head_box = np.array([30, 150, 70, 190], np.int32), np.array([20, 120, 80, 200], np.int32)

    def faces(left, dmap, band, finders=None):
        asked.append((band, finders))
        return [FaceHead(face_box, head_box, 0.6, 0.5)]

    monkeypatch.setattr(detector.face_cue, "faces", faces)
    det = detector.detect(frame, sparse)
    assert det.found and list(det.box) == list(head_box) and det.depth == pytest.approx(0.6)
    (band, finders), = asked
    assert finders == ("blazeface",) and band[0] == 0.4 and band[1] == pytest.approx(2.5 - NEARER_FACE_M, abs=0.1)
