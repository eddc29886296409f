"""The skin-colour head detector (stereohead.frontend.detect.skin) on the synthetic scene of test_detect.py."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.detect.skin import SkinColourModel, SkinHeadDetector
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()


def _face_box(scene: dict) -> np.ndarray:
    """A Viola-Jones-like box on the synthetic face: the central part of the head box."""
    x0, y0, x1, y1 = scene["box"]
    w, h = x1 - x0, y1 - y0
    return np.array([x0 + 0.2 * w, y0 + 0.25 * h, x1 - 0.2 * w, y1 - 0.15 * h])


def test_skin_colour_model_separates_skin_from_background(scene):
    model = SkinColourModel.from_face(scene["left"], _face_box(scene))
    p = model.probability(scene["left"])
    assert p.shape == scene["mask"].shape and p.dtype == np.float32
    assert 0.0 <= p.min() and p.max() <= 1.0
    assert np.median(p[scene["mask"]]) > 0.8
    assert np.median(p[~scene["mask"]]) < 0.1
    assert model.skin.sum() == pytest.approx(1.0) and model.background.sum() == pytest.approx(1.0)
    # Too dark to have a colour: probability 0.
    assert model.probability(np.zeros((4, 4, 3), np.uint8)).max() == 0.0


def test_skin_colour_model_adaptation(scene):
    model = SkinColourModel.from_face(scene["left"], _face_box(scene))
    same = model.updated(scene["left"], scene["mask"], 0.0)
    assert np.array_equal(same.skin, model.skin) and np.array_equal(same.background, model.background)
    # Rate 1 replaces H+ by the histogram of the new skin mask, here the torso's colours.
    torso = (scene["depth"] > 1.03) & (scene["depth"] < 1.1) & ~scene["mask"]
    moved = model.updated(scene["left"], torso, 1.0)
    assert np.allclose(moved.skin, SkinColourModel.from_masks(scene["left"], torso, ~torso).skin)
    assert np.median(moved.probability(scene["left"])[torso]) > 0.8
    with pytest.raises(ValueError, match="rate"):
        model.updated(scene["left"], scene["mask"], 1.5)
    with pytest.raises(ValueError, match="empty"):
        SkinColourModel.from_face(scene["left"], [10, 10, 10, 20])


def test_skin_detector_needs_a_face_to_start(scene):
    detector = SkinHeadDetector(RIG)
    det = detector.detect(scene["left"], scene["dmap"])  # an ellipsoid is no Viola-Jones face
    assert not det.found and detector.model is None


def test_skin_detector_with_a_colour_model_finds_the_head_and_reset_forgets(scene):
    detector = SkinHeadDetector(RIG, adaptation=0.5)
    detector.model = SkinColourModel.from_face(scene["left"], _face_box(scene))
    before = detector.model
    det = detector.detect(scene["left"], scene["dmap"])
    assert det.found and det.method == "skin"
    assert box_iou(det.box, scene["box"]) >= 0.5
    assert abs(det.depth - scene["head_depth"]) <= 0.05 * scene["head_depth"]
    assert (det.mask & scene["mask"]).sum() >= 0.9 * det.mask.sum()
    assert detector.model is not before and not np.array_equal(detector.model.skin, before.skin)
    detector.reset()
    assert detector.model is None
    assert not detector.detect(scene["left"], scene["dmap"]).found  # back to needing a face
