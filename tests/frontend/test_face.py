"""The face cue (stereohead.frontend.detect.face): faces at their stereo depth, and the detector's fallback to them."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.detect.disparity import DisparityHeadDetector
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()


class _StubCascade:
    """Stands in for OpenCV's cascade: the face boxes (x, y, w, h) of the full-size image, scaled as asked."""

    def __init__(self, faces, full_width):
        self.faces, self.full_width = np.asarray(faces, float).reshape(-1, 4), full_width

    def detectMultiScale(self, gray, **kwargs):  # noqa: N802 - OpenCV's name
        return self.faces * (gray.shape[1] / self.full_width)


def _face_scene(face_depth: float, face_px: float = None):
    """A wall 3 m away, a face-sized patch of disparity at ``face_depth``, and the face box on it."""
    face_px = face_px if face_px is not None else RIG.fx * 0.14 / face_depth
    d = np.full((RIG.height, RIG.width), float(RIG.depth_to_disparity(3.0)), np.float32)
    x, y = 140.0, 60.0
    d[int(y):int(y + face_px), int(x):int(x + face_px)] = RIG.depth_to_disparity(face_depth)
    return DisparityMap(d, np.ones_like(d)), (x, y, face_px, face_px)


def test_face_cue_takes_a_face_of_face_size_in_the_band(monkeypatch):
    from stereohead.frontend.detect.face import HEAD_FROM_FACE, FaceCue

    dmap, face = _face_scene(1.0)
    cue = FaceCue(RIG, "haar")
    monkeypatch.setattr(cue, "_cascade", _StubCascade([face], RIG.width))
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    (found,) = cue.faces(frame, dmap, (0.6, 1.5))
    assert found.depth == pytest.approx(1.0, rel=0.02) and found.size_sigma < 1.0
    x, y, w, _ = face
    width, height = found.box[2] - found.box[0], found.box[3] - found.box[1]
    assert width == pytest.approx(HEAD_FROM_FACE[0] * w, abs=2)
    assert height == pytest.approx(HEAD_FROM_FACE[1] * w, abs=2)
    assert found.box[0] < x and found.box[2] > x + w  # the head is wider than the face
    # outside the band given, or of a size no face has at its depth (a face on a poster far
    # behind, or a face-like pattern on a wall), it is no head
    assert cue.faces(frame, dmap, (1.5, 3.0)) == []
    far_dmap, far_face = _face_scene(2.5, face_px=RIG.fx * 0.14 / 1.0)  # 2.5 times a face's size
    monkeypatch.setattr(cue, "_cascade", _StubCascade([far_face], RIG.width))
    assert cue.faces(frame, far_dmap, None) == []
    # without disparity on it, its depth is unknown: no head either
    blank = DisparityMap(np.full((RIG.height, RIG.width), np.nan, np.float32), np.zeros((RIG.height, RIG.width),
                                                                                       np.float32))
    monkeypatch.setattr(cue, "_cascade", _StubCascade([face], RIG.width))
    assert cue.faces(frame, blank, None) == []


def test_disparity_detector_falls_back_to_a_face_where_no_mass_holds_a_head(monkeypatch):
    dmap, face = _face_scene(1.0)  # a face-sized square: too small and flat for a head mass
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    without = DisparityHeadDetector(RIG, face_cue=False)
    assert not without.detect(frame, dmap).found
    detector = DisparityHeadDetector(RIG, band=(0.6, 1.5), face_finder="haar")
    monkeypatch.setattr(detector.face_cue, "_cascade", _StubCascade([face], RIG.width))
    det = detector.detect(frame, dmap)
    assert det.found and det.depth == pytest.approx(1.0, rel=0.02)
    x, y, w, h = face
    assert box_iou(det.box, [x, y, x + w, y + h]) > 0.3 and det.mask[int(y + h / 2), int(x + w / 2)]


def test_face_first_takes_a_face_in_view_over_a_head_mass(monkeypatch):
    from tests.frontend.test_detect import _near_map

    dmap, truth = _near_map("head")  # a head mass 0.6 m away
    face_px = RIG.fx * 0.14 / 0.6
    x, y = 230.0, 40.0  # a face of a face's size at the head's depth, apart from it (flat: no head mass)
    d = dmap.disparity.copy()
    d[int(y):int(y + face_px), int(x):int(x + face_px)] = RIG.depth_to_disparity(0.6)
    dmap = DisparityMap(d, dmap.confidence)
    frame = np.zeros((RIG.height, RIG.width), np.uint8)
    detectors = {first: DisparityHeadDetector(RIG, band=(0.4, 1.5), face_finder="haar", face_first=first,
                                              face_check=False)
                 for first in (False, True)}
    for detector in detectors.values():
        monkeypatch.setattr(detector.face_cue, "_cascade", _StubCascade([(x, y, face_px, face_px)], RIG.width))
    masses = detectors[False].detect(frame, dmap)
    assert masses.found and box_iou(masses.box, truth) >= 0.6  # by default the mass, the face unasked
    face = detectors[True].detect(frame, dmap)
    assert face.found and box_iou(face.box, [x, y, x + face_px, y + face_px]) > 0.3
    assert box_iou(face.box, truth) == 0.0 and face.depth == pytest.approx(0.6, rel=0.02)
    with pytest.raises(ValueError, match="face_first needs the face cue"):
        DisparityHeadDetector(RIG, face_cue=False, face_first=True)
    assert DisparityHeadDetector(RIG, face_finder="haar").face_cue.unmeasured  # by default
    assert not DisparityHeadDetector(RIG, face_finder="haar", face_unmeasured=False).face_cue.unmeasured


def test_face_check_takes_a_face_outside_the_mass_head_and_keeps_one_inside(monkeypatch):
    from tests.frontend.test_detect import _near_map

    dmap, truth = _near_map("head")  # a head mass 0.6 m away
    face_px = RIG.fx * 0.14 / 0.6
    frame = np.zeros((RIG.height, RIG.width), np.uint8)

    def detector(faces, check=True):
        det = DisparityHeadDetector(RIG, band=(0.4, 1.5), face_finder="haar", face_check=check)
        monkeypatch.setattr(det.face_cue, "_cascade", _StubCascade(faces, RIG.width))
        return det

    # a face of a face's size at the head's depth, apart from the mass (a flat patch: no head mass)
    x, y = 230.0, 40.0
    d = dmap.disparity.copy()
    d[int(y):int(y + face_px), int(x):int(x + face_px)] = RIG.depth_to_disparity(0.6)
    apart = DisparityMap(d, dmap.confidence)
    elsewhere = detector([(x, y, face_px, face_px)]).detect(frame, apart)
    assert elsewhere.found and box_iou(elsewhere.box, truth) == 0.0
    assert box_iou(elsewhere.box, [x, y, x + face_px, y + face_px]) > 0.3
    unasked = detector([(x, y, face_px, face_px)], check=False).detect(frame, apart)
    assert unasked.found and box_iou(unasked.box, truth) >= 0.6
    # the face inside the mass head's box: the mass's head stands, box and mask
    x0, y0, x1, y1 = (float(v) for v in truth)
    inside = (0.5 * (x0 + x1) - face_px / 2, y0 + 0.2 * (y1 - y0), face_px, face_px)
    checking = detector([inside])
    assert checking.face_cue.faces(frame, dmap, checking.band)  # the face is asked and passes the cue's tests
    kept = checking.detect(frame, dmap)
    assert kept.found and np.array_equal(kept.box, unasked.box) and np.array_equal(kept.mask, unasked.mask)
    # no face at all: the mass's head
    alone = detector([]).detect(frame, dmap)
    assert alone.found and np.array_equal(alone.box, unasked.box)
