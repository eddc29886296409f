"""Stereo rig calibration: intrinsics, disparity and OpenCV extrinsics."""

import math

import cv2
import numpy as np
import pytest

from stereohead.rig import StereoRig


def test_default_is_mega_d_like():
    rig = StereoRig.from_lens()
    assert (rig.width, rig.height) == (320, 240)
    hfov = 2 * np.degrees(np.arctan(rig.width / 2 / rig.fx))
    assert 55 < hfov < 60
    # the face's relief at 2 m spans under 1 px of disparity, as the issue says
    relief = rig.depth_to_disparity(1.9) - rig.depth_to_disparity(2.0)
    assert 0.3 < relief < 1.0


def test_disparity_depth_inverse_and_nan():
    rig = StereoRig.from_fov(640, 480, baseline=0.12)
    z = np.array([0.5, 1.0, 3.0])
    np.testing.assert_allclose(rig.disparity_to_depth(rig.depth_to_disparity(z)), z)
    assert np.isnan(rig.depth_to_disparity(np.array([0.0, -1.0]))).all()


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_opencv_extrinsics_reproject_disparity(orientation):
    rig = StereoRig.from_fov(320, 240, orientation=orientation)
    cal = rig.opencv_calibration()
    X = np.array([[0.1, -0.05, 2.0]])
    x_left, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cal["K1"], cal["D1"])
    rvec, _ = cv2.Rodrigues(cal["R"])
    x_right, _ = cv2.projectPoints(X, rvec, cal["T"], cal["K2"], cal["D2"])
    shift = (x_left - x_right).ravel()
    d = rig.depth_to_disparity(2.0)
    if orientation == "horizontal":
        np.testing.assert_allclose(shift, [d, 0], atol=1e-9)
    else:
        np.testing.assert_allclose(shift, [0, d], atol=1e-9)


def test_principal_point_projects_optical_axis():
    rig = StereoRig.from_fov(320, 240)
    np.testing.assert_allclose(rig.project(np.array([[0, 0, 3.0]]))[0], [rig.cx, rig.cy])


def test_bad_rigs_are_refused():
    with pytest.raises(ValueError, match="orientation"):
        StereoRig.from_fov(orientation="diagonal")
    with pytest.raises(ValueError, match="baseline"):
        StereoRig.from_fov(baseline=0.0)
    with pytest.raises(ValueError, match="field of view"):
        StereoRig.from_fov(hfov_deg=200)
    assert StereoRig.from_dict(StereoRig.from_fov().to_dict()) == StereoRig.from_fov()


def test_disparity_to_depth_of_a_float_is_the_arrays_value_as_a_float():
    rig = StereoRig.from_fov(640, 480, 58.0, 0.09)
    values = [0.37, 1.0, 12.5, 47.25, 0.0, -3.0, float("nan")]
    as_array = rig.disparity_to_depth(np.array(values))
    for d, expected in zip(values, as_array):
        got = rig.disparity_to_depth(d)
        assert isinstance(got, float)
        assert (math.isnan(got) and math.isnan(expected)) or got == expected
