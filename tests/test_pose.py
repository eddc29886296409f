"""The pan/tilt/roll convention, checked geometrically."""

import numpy as np
import pytest

from stereohead.pose import MIRROR_SIGNS, NOSE_DIRECTION, UP_DIRECTION, Pose, check_pose, matrix_to_pose, pose_to_matrix


def test_zero_pose_faces_the_camera():
    R = pose_to_matrix(0, 0, 0)
    np.testing.assert_allclose(R, np.eye(3))
    # the nose points at the camera (-z), the top of the head up in the image (-y)
    np.testing.assert_allclose(R @ NOSE_DIRECTION, [0, 0, -1])


@pytest.mark.parametrize("angle", [10.0, 45.0, 90.0])
def test_signs(angle):
    nose_pan = pose_to_matrix(angle, 0, 0) @ NOSE_DIRECTION
    assert nose_pan[0] > 0 and abs(nose_pan[1]) < 1e-12  # turns to image right, stays level
    nose_tilt = pose_to_matrix(0, angle, 0) @ NOSE_DIRECTION
    assert nose_tilt[1] < 0 and abs(nose_tilt[0]) < 1e-12  # looks up (image -y)
    top_roll = pose_to_matrix(0, 0, angle) @ UP_DIRECTION
    assert top_roll[0] > 0  # top of the head towards image right
    np.testing.assert_allclose(pose_to_matrix(0, 0, angle) @ NOSE_DIRECTION, NOSE_DIRECTION, atol=1e-12)
    # the angle between rest and rotated nose is the angle itself
    assert np.degrees(np.arccos(np.clip(nose_pan @ NOSE_DIRECTION, -1, 1))) == pytest.approx(angle)


def test_order_is_pan_then_tilt_then_roll_intrinsic():
    # Intrinsic order: after a 90 deg pan, tilting raises the nose (which now points along +x) upwards.
    nose = pose_to_matrix(90, 30, 0) @ NOSE_DIRECTION
    np.testing.assert_allclose(nose, [np.cos(np.radians(30)), -np.sin(np.radians(30)), 0], atol=1e-12)


def test_matrix_to_pose_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = Pose(rng.uniform(-180, 180), rng.uniform(-89, 89), rng.uniform(-180, 180))
        R = p.matrix()
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        q = matrix_to_pose(R)
        np.testing.assert_allclose(q.as_array(), p.as_array(), atol=1e-9)


def test_mirror_signs_describe_the_mirrored_head():
    # Mirroring the image (camera x -> -x) turns a head at R into M R M; that is the pose MIRROR_SIGNS gives.
    M = np.diag([-1.0, 1.0, 1.0])
    rng = np.random.default_rng(3)
    for pan, tilt, roll in rng.uniform([-170, -80, -170], [170, 80, 170], (20, 3)):
        mirrored = M @ pose_to_matrix(pan, tilt, roll) @ M
        np.testing.assert_allclose(mirrored, pose_to_matrix(*(MIRROR_SIGNS * [pan, tilt, roll])), atol=1e-12)


def test_check_pose_names_the_angle():
    check_pose(90, -90, 180)
    with pytest.raises(ValueError, match="tilt"):
        check_pose(0, 95, 0)
    with pytest.raises(ValueError, match="pan"):
        check_pose(float("nan"), 0, 0)
