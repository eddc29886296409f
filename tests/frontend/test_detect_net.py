"""The head net's inputs, weights' files and detector (stereohead.frontend.detect.net)."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect import DETECTORS, make_detector
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.detect.net import (
    GRID_HEIGHT,
    INVERSE_DEPTH_SCALE,
    NetHeadDetector,
    head_net,
    load_head_net,
    net_grid,
    net_inputs,
    save_head_net,
)
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

RIG = StereoRig(320, 240, 288.0, 288.0, 159.5, 119.5, 0.09, "horizontal")


def _wall_and_head(head_depth: float = 1.0, wall_depth: float = 3.0, cx: float = 160.0, cy: float = 100.0):
    """Disparity of a wall with a head-sized ellipse before it, its mask, and the head's true box."""
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float32)
    a, b = 0.5 * 0.155 * RIG.fx / head_depth, 0.5 * 0.22 * RIG.fy / head_depth
    head = ((u - cx) / a) ** 2 + ((v - cy) / b) ** 2 <= 1.0
    d = np.full(head.shape, RIG.depth_to_disparity(wall_depth), np.float32)
    d[head] = RIG.depth_to_disparity(head_depth)
    return DisparityMap(d, np.ones_like(d)), head, [cx - a, cy - b, cx + a, cy + b]


def test_net_grid_keeps_the_aspect_in_multiples_of_8():
    assert net_grid(640, 480) == net_grid(320, 240) == (160, GRID_HEIGHT)
    w, h = net_grid(1280, 720)
    assert h == GRID_HEIGHT and w % 8 == 0 and abs(w / h - 16 / 9) < 0.05


def test_net_inputs_hold_standardised_gray_inverse_depth_and_where_it_was_matched():
    dmap, head, _ = _wall_and_head(head_depth=1.0, wall_depth=2.0)
    d = dmap.disparity.copy()
    d[:, :40] = np.nan  # unmatched band at the left border
    gray = np.random.default_rng(0).integers(0, 256, (RIG.height, RIG.width), dtype=np.uint8)
    x = net_inputs(gray, DisparityMap(d, np.ones_like(d)), RIG)
    assert x.shape == (3, GRID_HEIGHT, 160) and x.dtype == np.float32
    assert abs(float(x[0].mean())) < 1e-3 and abs(float(x[0].std()) - 1.0) < 0.02
    # the wall's inverse depth, scaled; none, and not matched, in the band at the left border
    assert np.median(x[1, :, 40:]) == pytest.approx(INVERSE_DEPTH_SCALE / 2.0, rel=1e-3)
    assert (x[1, :, :18] == 0).all() and (x[2, :, :18] == 0).all() and (x[2, :, 25:] == 1).all()
    # the head is nearer: its cells hold more
    assert x[1, GRID_HEIGHT * 100 // 240, 80] == pytest.approx(INVERSE_DEPTH_SCALE / 1.0, rel=1e-3)


def test_a_saved_head_net_loads_with_the_same_outputs_and_a_foreign_folder_is_refused(tmp_path):
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    net = head_net((8, 16))
    net.eval()
    save_head_net(net, tmp_path / "n", {"note": "test"})
    again = load_head_net(tmp_path / "n")
    x = torch.randn(2, 3, 24, 32)
    with torch.inference_mode():
        assert torch.equal(net(x), again(x)) and net(x).shape == (2, 1, 24, 32)
    assert again.info["note"] == "test"
    with pytest.raises(ValueError, match="no head net"):
        load_head_net(tmp_path)


@pytest.fixture
def detector_with_map(tmp_path, monkeypatch):
    """A net detector whose head map is the one given (the post-processing under test)."""
    pytest.importorskip("torch")
    save_head_net(head_net((8, 16)), tmp_path / "n", {})

    def make(head_cells: np.ndarray, **options) -> NetHeadDetector:
        det = NetHeadDetector(RIG, net_folder=tmp_path / "n", **options)
        monkeypatch.setattr(det, "head_map", lambda left, dmap: head_cells.astype(np.float32))
        return det

    return make


def _cells(mask: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(mask.astype(np.float32), net_grid(RIG.width, RIG.height), interpolation=cv2.INTER_AREA)


def test_the_net_detector_boxes_the_head_blob_at_its_stereo_depth(detector_with_map):
    dmap, head, truth = _wall_and_head(head_depth=1.0)
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    det = detector_with_map(_cells(head)).detect(frame, dmap)
    assert det.found and det.method == "net" and box_iou(det.box, truth) >= 0.75
    assert det.depth == pytest.approx(1.0, rel=0.02) and det.mask[head].mean() > 0.8


def test_the_net_detector_drops_blobs_of_no_heads_size_or_outside_the_band(detector_with_map):
    dmap, head, _ = _wall_and_head(head_depth=1.0)
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    wall = np.zeros_like(head)
    wall[20:220, 20:300] = True  # a blob the size of the wall at its depth: no head
    assert not detector_with_map(_cells(wall & ~head)).detect(frame, dmap).found
    assert not detector_with_map(_cells(head), band=(2.0, 4.0)).detect(frame, dmap).found
    assert detector_with_map(_cells(head), band=(0.5, 2.0)).detect(frame, dmap).found


def test_the_net_detector_takes_the_nearest_of_two_heads(detector_with_map):
    near, near_head, near_box = _wall_and_head(head_depth=1.0, cx=90.0)
    far, far_head, _ = _wall_and_head(head_depth=2.0, cx=240.0)
    d = np.minimum(near.disparity, far.disparity)
    d[near_head] = near.disparity[near_head]
    d[far_head] = far.disparity[far_head]
    det = detector_with_map(_cells(near_head | far_head)).detect(np.zeros((RIG.height, RIG.width), np.uint8),
                                                                DisparityMap(d, np.ones_like(d)))
    assert det.found and det.depth == pytest.approx(1.0, rel=0.02) and box_iou(det.box, near_box) >= 0.75


def test_the_net_is_a_registered_detector():
    assert DETECTORS["net"] is NetHeadDetector
    with pytest.raises(ValueError, match="threshold"):
        make_detector("net", RIG, threshold=1.5)
