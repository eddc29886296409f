"""Following a found head between full detections (stereohead.frontend.track and FrontEnd(track=...)).

On the synthetic head scene (the head_scene fixture): the window found in the next frame is the
full detection's box, only the window is matched, and full detections come back when
the window holds no head and every ``redetect_every`` frames.
"""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.track import TrackSettings, head_window
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()  # the head_scene fixture's rig
RIG640 = StereoRig.from_fov(640, 480)


@pytest.fixture(scope="module")
def scenes(head_scene) -> dict:
    moved = np.array([0.05, -0.05, 0.95])  # 5 cm right of and 5 cm nearer than the still head
    return {"still": head_scene(), "moved": head_scene(centre=moved)}


def test_the_window_holds_the_grown_box_and_the_search_reaches_a_nearer_face():
    settings = TrackSettings(margin=0.5, disparity_share=0.3, disparity_pad_px=2.0)
    box = np.array([300, 200, 340, 250])
    window, reach, scale = head_window(box, 2.0, RIG640, settings, max_disparity=208)
    assert window == (280, 175, 360, 275)
    disparity = RIG640.disparity_focal * RIG640.baseline / 2.0
    assert reach == pytest.approx(disparity * 1.3 + 2.0)
    assert scale == 1  # a 40 px head keeps its pixels
    # Clipped to the image, and never beyond the full search.
    window, reach, _ = head_window(np.array([0, 0, 40, 50]), 0.3, RIG640, settings, max_disparity=64)
    assert window[:2] == (0, 0) and reach == 64


def test_a_large_head_is_matched_at_a_smaller_size():
    settings = TrackSettings(head_pixels=40)
    scales = [head_window(np.array([100, 100, 100 + w, 100 + w]), 1.0, RIG640, settings, 208)[2]
              for w in (60, 80, 159, 160, 300)]
    assert scales == [1, 2, 2, 4, 4]


@pytest.mark.parametrize("field, value", [("margin", -0.1), ("disparity_share", 1.0), ("disparity_pad_px", -1),
                                          ("head_pixels", 4), ("redetect_every", 0), ("face_cue", "yes"),
                                          ("coarse_redetect", 1)])
def test_bad_track_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TrackSettings(**{field: value})


def test_the_next_frame_finds_the_same_head_in_its_window(scenes):
    still = scenes["still"]
    full = FrontEnd(RIG).process(still["left"], still["right"])
    front = FrontEnd(RIG, track=True)
    first = front.process(still["left"], still["right"])
    second = front.process(still["left"], still["right"])
    assert first.detection.found and not first.tracked
    assert second.tracked and second.detection.found
    np.testing.assert_array_equal(first.detection.box, full.detection.box)
    assert box_iou(second.detection.box, full.detection.box) >= 0.9
    assert abs(second.detection.depth - full.detection.depth) < 0.02
    # The same pattern but where a pixel at the window's matching edge differs.
    assert (np.abs(second.pattern - full.pattern) <= 0.05).mean() >= 0.99
    # Only the window was matched: no disparity far from the head.
    x0, y0, x1, y1 = full.detection.box
    w, h = x1 - x0, y1 - y0
    outside = np.ones((RIG.height, RIG.width), bool)
    outside[max(0, y0 - h):y1 + h, max(0, x0 - w):x1 + w] = False
    assert not np.isfinite(second.dmap.disparity[outside]).any()
    assert np.isfinite(full.dmap.disparity[outside]).mean() > 0.5


def test_a_head_that_moved_is_followed(scenes):
    front = FrontEnd(RIG, track=True)
    front.process(scenes["still"]["left"], scenes["still"]["right"])
    moved = front.process(scenes["moved"]["left"], scenes["moved"]["right"])
    alone = FrontEnd(RIG).process(scenes["moved"]["left"], scenes["moved"]["right"])
    assert moved.tracked and box_iou(moved.detection.box, alone.detection.box) >= 0.9


def test_full_detections_come_back_every_few_frames_and_when_the_head_is_gone(scenes):
    still = scenes["still"]
    front = FrontEnd(RIG, track=TrackSettings(redetect_every=3))
    tracked = [front.process(still["left"], still["right"]).tracked for _ in range(8)]
    assert tracked == [False, True, True, True, False, True, True, True]
    wall = np.full_like(still["left"], 128)  # nothing to match: no head in the window nor the frame
    gone = front.process(wall, wall)
    assert not gone.tracked and not gone.detection.found
    assert not front.process(still["left"], still["right"]).tracked  # no track to follow: a full detection
    front.reset()
    assert not front.process(still["left"], still["right"]).tracked


def test_a_full_detection_after_a_large_followed_head_matches_the_frame_at_half_size(scenes):
    still = scenes["still"]
    alone = FrontEnd(RIG).process(still["left"], still["right"])
    for coarse in (True, False):
        # head_pixels 20: the scene's head (about 70 px wide) is followed at half size
        front = FrontEnd(RIG, track=TrackSettings(head_pixels=20, redetect_every=1, coarse_redetect=coarse))
        first, second, third = (front.process(still["left"], still["right"]) for _ in range(3))
        assert [first.tracked, second.tracked, third.tracked] == [False, True, False]
        # the first frame has no head to go by: a full-size match, as without tracking
        np.testing.assert_array_equal(first.dmap.disparity, alone.dmap.disparity)
        if not coarse:
            np.testing.assert_array_equal(third.dmap.disparity, alone.dmap.disparity)
            continue
        # the periodic detection: the whole frame (not a window), each value on a 2x2 cell
        d = third.dmap.disparity
        assert np.isfinite(d).mean() >= 0.8 * np.isfinite(alone.dmap.disparity).mean()
        cells = d[:RIG.height // 2 * 2, :RIG.width // 2 * 2].reshape(RIG.height // 2, 2, RIG.width // 2, 2)
        same = np.isclose(cells, cells[:, :1, :, :1], equal_nan=True).all(axis=(1, 3))
        assert same.all()
        assert third.detection.found and box_iou(third.detection.box, alone.detection.box) >= 0.8
        assert abs(third.detection.depth - alone.detection.depth) < 0.03


def test_a_window_without_a_head_mass_asks_the_face_cue_only_when_told(scenes, monkeypatch):
    from stereohead.frontend.detect.face import FaceCue, FaceHead

    asked = []

    def faces_in_windows(self, left, dmap, band, finders=None):
        # a face in the middle of any window of the frame, none in the whole frame
        h, w = np.shape(left)[:2]
        asked.append((w, h))
        if (w, h) == (RIG.width, RIG.height):
            return []
        box = np.array([w // 4, h // 4, 3 * w // 4, 3 * h // 4], np.int32)
        return [FaceHead(box, box, 1.0, 0.5)]

    monkeypatch.setattr(FaceCue, "faces", faces_in_windows)
    still = scenes["still"]
    wall = np.full_like(still["left"], 128)  # no head mass anywhere
    for face_cue in (False, True):
        asked.clear()
        front = FrontEnd(RIG, track=TrackSettings(face_cue=face_cue))
        first = front.process(still["left"], still["right"])
        asked.clear()  # the first frame's full detection asks too (face_check); the second frame's counts
        window, _, _ = head_window(first.detection.box, first.detection.depth, RIG, front.track,
                                   front.stereo.num_disparities)
        result = front.process(wall, wall)
        if not face_cue:
            assert not result.tracked and not result.detection.found
            assert asked == [(RIG.width, RIG.height)]  # only the full detection asked
            continue
        # the window's face, in the frame's pixels: no full detection was needed
        x0, y0, x1, y1 = window
        w, h = x1 - x0, y1 - y0
        assert result.tracked and result.detection.found
        np.testing.assert_array_equal(result.detection.box, [x0 + w // 4, y0 + h // 4, x0 + 3 * w // 4,
                                                            y0 + 3 * h // 4])
        assert asked == [(w, h)]


def test_tracking_needs_a_detector_that_searches_windows():
    with pytest.raises(ValueError, match="cannot search a window"):
        FrontEnd(RIG, detector="skin", track=True)
    with pytest.raises(ValueError, match="track must be"):
        FrontEnd(RIG, track="yes")
    assert FrontEnd(RIG).track is None and FrontEnd(RIG, track=True).track == TrackSettings()
