"""BlazeFace (stereohead.frontend.detect.blazeface) and the face cue's measured head (detect.face)."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect.blazeface import BLAZEFACE_MODEL, GRID, INPUT_PX, BlazeFace, Face
from stereohead.frontend.detect.disparity import DisparityHeadDetector
from stereohead.frontend.detect.face import BOX_BELOW_FACE, HEAD_FROM_BLAZEFACE, FaceCue, head_extent
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()


class _StubSession:
    """Stands in for the onnxruntime session: fixed raw outputs, and the input it was given."""

    def __init__(self, raw: np.ndarray, logits: np.ndarray):
        self.raw, self.logits, self.given = raw, logits, None

    def get_inputs(self):
        class _Input:
            name = "input"
        return [_Input()]

    def run(self, _, feeds):
        self.given = feeds["input"]
        return [self.raw[None], self.logits[None, :, None]]


def _outputs(faces: list[tuple[int, float, float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Raw outputs with the given anchors scoring a face: (anchor index, dx, dy, size, logit), input pixels."""
    raw = np.zeros((GRID * GRID, 16), np.float32)
    logits = np.full(GRID * GRID, -20.0, np.float32)
    for index, dx, dy, size, logit in faces:
        raw[index, :4] = dx, dy, size, size
        raw[index, 4:] = np.tile([dx, dy], 6)  # every keypoint at the box's centre
        logits[index] = logit
    return raw, logits


def _anchor(col: int, row: int) -> int:
    return row * GRID + col


def test_the_shipped_model_runs_and_finds_no_face_in_a_blank_or_noisy_image():
    assert BLAZEFACE_MODEL.is_file()
    finder = BlazeFace()
    assert finder(np.full((240, 320), 128, np.uint8)) == []
    noise = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    assert finder(noise) == []


def test_boxes_come_back_in_image_pixels_through_the_letterbox(monkeypatch):
    # a 640x480 image letterboxed into 192x192: scale 0.3, 24 rows of black above and below
    finder = BlazeFace()
    raw, logits = _outputs([(_anchor(24, 24), 0.0, 0.0, 30.0, 3.0)])  # an anchor at the input's centre
    stub = _StubSession(raw, logits)
    monkeypatch.setattr(finder, "_session", stub)
    (face,) = finder(np.zeros((480, 640, 3), np.uint8))
    scale = INPUT_PX / 640
    centre_in = (24 + 0.5) / GRID * INPUT_PX  # the anchor's centre, input pixels
    pad_y = (INPUT_PX - round(480 * scale)) // 2
    expected_cx, expected_cy = centre_in / scale, (centre_in - pad_y) / scale
    half = 30.0 / scale / 2
    assert np.allclose(face.box, [expected_cx - half, expected_cy - half, expected_cx + half, expected_cy + half],
                       atol=1e-3)
    assert face.score == pytest.approx(1 / (1 + np.exp(-3.0)))
    assert np.allclose(face.keypoints, [[expected_cx, expected_cy]] * 6, atol=1e-3)
    # the input: RGB scaled to [-1, 1], channels first, black where the letterbox pads
    assert stub.given.shape == (1, 3, INPUT_PX, INPUT_PX)
    assert stub.given[0, :, 0, 0] == pytest.approx([-1.0] * 3)


def test_overlapping_boxes_of_one_face_are_averaged_by_score_and_apart_ones_kept(monkeypatch):
    finder = BlazeFace()
    # two neighbouring anchors on one face (their boxes overlap), a third far from them
    raw, logits = _outputs([(_anchor(10, 10), 0.0, 0.0, 40.0, 4.0), (_anchor(11, 10), 0.0, 0.0, 40.0, 1.0),
                            (_anchor(40, 40), 0.0, 0.0, 20.0, 2.0)])
    monkeypatch.setattr(finder, "_session", _StubSession(raw, logits))
    faces = finder(np.zeros((INPUT_PX, INPUT_PX, 3), np.uint8))
    assert len(faces) == 2
    first, second = faces
    assert first.score > second.score
    w_hi, w_lo = 1 / (1 + np.exp(-4.0)), 1 / (1 + np.exp(-1.0))
    step = INPUT_PX / GRID
    centre = (10.5 * step * w_hi + 11.5 * step * w_lo) / (w_hi + w_lo)  # between the two, nearer the surer
    assert 0.5 * (first.box[0] + first.box[2]) == pytest.approx(centre, abs=1e-3)
    assert 0.5 * (second.box[0] + second.box[2]) == pytest.approx(40.5 * step, abs=1e-3)
    # below the least score: nothing
    raw, logits = _outputs([(_anchor(10, 10), 0.0, 0.0, 40.0, -1.0)])
    monkeypatch.setattr(finder, "_session", _StubSession(raw, logits))
    assert finder(np.zeros((INPUT_PX, INPUT_PX, 3), np.uint8)) == []


def test_bad_images_are_refused():
    with pytest.raises(ValueError, match="uint8"):
        BlazeFace()(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(FileNotFoundError):
        BlazeFace("/no/such/model.onnx")


# --------------------------------------------------------------------------- the measured head


def _head_scene(depth: float = 0.8, board: bool = False):
    """A wall 3 m away, a head (face and hair above it) at ``depth``, optionally a board beside it at its depth."""
    d = np.full((RIG.height, RIG.width), float(RIG.depth_to_disparity(3.0)), np.float32)
    head_d = float(RIG.depth_to_disparity(depth))
    fw = RIG.fx * 0.15 / depth  # the face box, px
    fx0, fy0 = 120.0, 100.0
    face = np.array([fx0, fy0, fx0 + fw, fy0 + fw])
    head = (int(fx0 - 0.1 * fw), int(fy0 - 0.6 * fw), int(fx0 + 1.1 * fw), int(fy0 + fw))  # hair above, ears beside
    d[head[1]:head[3], head[0]:head[2]] = head_d
    if board:  # a board held beside the head, a gap of a quarter face between them
        gap = int(0.25 * fw)
        d[int(fy0):int(fy0 + 1.5 * fw), head[2] + gap:head[2] + gap + int(fw)] = head_d
    return DisparityMap(d, np.ones_like(d)), face, head


def test_the_head_is_measured_about_its_face_at_its_depth():
    dmap, face, head = _head_scene()
    box = head_extent(dmap, face, 0.8, RIG)
    fw = face[2] - face[0]
    assert box[0] == pytest.approx(head[0], abs=1) and box[2] == pytest.approx(head[2], abs=1)
    assert box[1] == pytest.approx(head[1], abs=1)  # the hair above the face
    assert box[3] == pytest.approx(face[3] + BOX_BELOW_FACE * fw, abs=1)  # where a rendered head's box ends
    # a board at the head's depth beside it, apart from it, is left out
    board_dmap, _, _ = _head_scene(board=True)
    assert np.array_equal(head_extent(board_dmap, face, 0.8, RIG), box)
    # no disparity about the face: nothing to measure
    blank = DisparityMap(np.full_like(dmap.disparity, np.nan), np.zeros_like(dmap.confidence))
    assert head_extent(blank, face, 0.8, RIG) is None


def _stub_blazeface(cue: FaceCue, monkeypatch, faces: list[Face]) -> None:
    monkeypatch.setattr(cue, "_blazeface", lambda image: faces)


def test_the_face_cue_measures_the_head_and_falls_back_to_the_face_as_told(monkeypatch):
    dmap, face, head = _head_scene()
    nose = np.array([0.5 * (face[0] + face[2]), 0.5 * (face[1] + face[3])])
    found = [Face(face.astype(float), 0.9, np.tile(nose, (6, 1)))]
    frame = np.zeros((RIG.height, RIG.width, 3), np.uint8)
    cue = FaceCue(RIG, "blazeface", unmeasured=False)
    _stub_blazeface(cue, monkeypatch, found)
    (measured,) = cue.faces(frame, dmap, (0.4, 1.5))
    assert measured.depth == pytest.approx(0.8, rel=0.02)
    assert np.array_equal(measured.box, head_extent(dmap, face, measured.depth, RIG))
    # where the face's surroundings hold no disparity at its depth (only its centre does): the head box
    # the face implies by default, or no head where told
    sparse = np.full_like(dmap.disparity, float(RIG.depth_to_disparity(3.0)))
    qw = int((face[2] - face[0]) / 4)
    sparse[int(face[1]) + qw:int(face[3]) - qw, int(face[0]) + qw:int(face[2]) - qw] = RIG.depth_to_disparity(0.8)
    sparse_map = DisparityMap(sparse, np.ones_like(sparse))
    assert cue.faces(frame, sparse_map, (0.4, 1.5)) == []
    implying = FaceCue(RIG, "blazeface")
    _stub_blazeface(implying, monkeypatch, found)
    (implied,) = implying.faces(frame, sparse_map, (0.4, 1.5))
    width, height = implied.box[2] - implied.box[0], implied.box[3] - implied.box[1]
    assert width == pytest.approx(HEAD_FROM_BLAZEFACE[0] * (face[2] - face[0]), abs=2)
    assert height == pytest.approx(HEAD_FROM_BLAZEFACE[1] * (face[2] - face[0]), abs=2)
    with pytest.raises(ValueError, match="finder"):
        FaceCue(RIG, "dnn")


def test_the_detector_takes_no_face_cut_by_the_border(monkeypatch):
    dmap, face, head = _head_scene()
    frame = np.zeros((RIG.height, RIG.width, 3), np.uint8)
    detector = DisparityHeadDetector(RIG, band=(0.4, 1.5))
    flat = DisparityMap(np.where(np.isfinite(dmap.disparity), dmap.disparity, np.nan).astype(np.float32),
                        dmap.confidence)
    nose = np.tile([0.5 * (face[0] + face[2]), 0.5 * (face[1] + face[3])], (6, 1))
    _stub_blazeface(detector.face_cue, monkeypatch, [Face(face.astype(float), 0.9, nose)])
    det = detector._from_face(frame, flat)
    assert det.found and np.array_equal(det.box, head_extent(flat, face, det.depth, RIG))
    # the same face reaching past the right edge of what the matcher covers: not wholly in view
    cut = flat.disparity.copy()
    cut[:, int(face[2]) - 5:] = np.nan
    _stub_blazeface(detector.face_cue, monkeypatch, [Face(face.astype(float), 0.9, nose)])
    assert not detector._from_face(frame, DisparityMap(cut, flat.confidence)).found


def test_the_default_cue_asks_the_cascade_only_where_blazeface_gives_no_head(monkeypatch):
    dmap, face, head = _head_scene()
    frame = np.zeros((RIG.height, RIG.width, 3), np.uint8)
    nose = np.tile([0.5 * (face[0] + face[2]), 0.5 * (face[1] + face[3])], (6, 1))
    cue = FaceCue(RIG)
    assert cue.finder == "blazeface+haar"
    asked = []

    class _Cascade:
        def detectMultiScale(self, gray, **kwargs):  # noqa: N802 - OpenCV's name
            asked.append(gray.shape)
            scale = gray.shape[1] / RIG.width
            x, y = face[0], face[1]
            w = (face[2] - face[0]) * 0.9  # the cascade's box is brows to mouth, a little smaller
            return np.array([[x, y, w, w]]) * scale

    monkeypatch.setattr(cue, "_cascade", _Cascade())
    _stub_blazeface(cue, monkeypatch, [Face(face.astype(float), 0.9, nose)])
    (by_blazeface,) = cue.faces(frame, dmap, (0.4, 1.5))
    assert asked == [] and np.array_equal(by_blazeface.box, head_extent(dmap, face, by_blazeface.depth, RIG))
    _stub_blazeface(cue, monkeypatch, [])
    (by_cascade,) = cue.faces(frame, dmap, (0.4, 1.5))
    assert len(asked) == 1 and by_cascade.depth == pytest.approx(0.8, rel=0.02)
    assert not np.array_equal(by_cascade.box, by_blazeface.box)  # the cascade's own head box
