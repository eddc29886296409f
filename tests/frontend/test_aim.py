"""The virtual camera aimed at the head: its geometry, the poses against it and the patterns it sees."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.aim import (
    Aim,
    aim_rotation,
    aimed_pose,
    box_ray_angles,
    camera_pose,
    check_aim,
    ray_angles,
    remove_ray_share,
)
from stereohead.frontend.pattern import extract_pattern
from stereohead.pose import matrix_to_pose, pose_to_matrix
from stereohead.rig import StereoRig

RIG = StereoRig(640, 480, 576.0, 576.0, 319.5, 239.5, 0.09, "horizontal")
#: Semi-axes of the test head (metres, head frame: x right, y down, z away from the face).
SEMI = np.array([0.08, 0.11, 0.10])


def _ray_to(point) -> np.ndarray:
    u, v = point
    d = np.array([(u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy, 1.0])
    return d / np.linalg.norm(d)


@pytest.mark.parametrize("point", [(319.5, 239.5), (600.0, 239.5), (319.5, 20.0), (40.0, 450.0), (500.0, 100.0)])
def test_aim_rotation_looks_along_the_ray_and_keeps_its_x_axis_level(point):
    R = aim_rotation(RIG, point)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], _ray_to(point), atol=1e-12)
    assert abs(R[1, 0]) < 1e-12  # the aimed camera's x axis lies in the camera's x-z plane
    assert R[0, 0] > 0


def test_the_principal_point_is_aimed_at_by_the_camera_itself():
    np.testing.assert_allclose(aim_rotation(RIG, (RIG.cx, RIG.cy)), np.eye(3), atol=1e-12)


def test_a_head_off_axis_facing_the_camera_faces_the_aimed_camera():
    # 23 deg right of the axis, the face turned to the camera: pan -23 against the camera's axes,
    # the pose 0 against the camera aimed at it (the real-faces issue's example).
    point = (RIG.cx + RIG.fx * np.tan(np.radians(23.0)), RIG.cy)
    R = aim_rotation(RIG, point)
    facing = R  # the head frame's z (away from the face) along the ray: the nose points at the camera
    np.testing.assert_allclose(matrix_to_pose(facing).as_array(), [-23.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(aimed_pose(matrix_to_pose(facing).as_array(), R), [0.0, 0.0, 0.0], atol=1e-9)


def test_poses_against_the_aim_turn_back_exactly():
    rng = np.random.default_rng(3)
    for _ in range(50):
        R = aim_rotation(RIG, rng.uniform([0, 0], [RIG.width, RIG.height]))
        pose = rng.uniform([-90, -40, -20], [90, 40, 20])
        aimed = aimed_pose(pose, R)
        np.testing.assert_allclose(camera_pose(aimed, R), pose, atol=1e-9)
        np.testing.assert_allclose(pose_to_matrix(*pose), R @ pose_to_matrix(*aimed), atol=1e-12)


def test_aimed_pixels_are_the_projection_of_the_aimed_camera_and_its_depth():
    rng = np.random.default_rng(5)
    aim = Aim.at_box(RIG, (430, 60, 530, 190))
    points = rng.uniform([-1.0, -0.8, 1.0], [1.0, 0.8, 4.0], (40, 3))
    u, v = RIG.fx * points[:, 0] / points[:, 2] + RIG.cx, RIG.fy * points[:, 1] / points[:, 2] + RIG.cy
    aimed = points @ aim.rotation  # R^T X for each row
    x, y = aim.from_image(u, v)
    np.testing.assert_allclose(x, RIG.fx * aimed[:, 0] / aimed[:, 2], atol=1e-9)
    np.testing.assert_allclose(y, RIG.fy * aimed[:, 1] / aimed[:, 2], atol=1e-9)
    back_u, back_v = aim.to_image(x, y)
    np.testing.assert_allclose(np.c_[back_u, back_v], np.c_[u, v], atol=1e-9)
    np.testing.assert_allclose(points[:, 2] * aim.depth_scale(v, u), aimed[:, 2], atol=1e-12)


def test_the_aimed_box_is_centred_on_the_aim():
    box = (430, 60, 530, 190)
    x0, y0, x1, y1 = Aim.at_box(RIG, box).box(box)
    assert (x0 + x1) / 2 - 0.5 == pytest.approx(0.0, abs=1.5)
    assert (y0 + y1) / 2 - 0.5 == pytest.approx(0.0, abs=1.5)
    # off the axis the image stretches a head: the aimed camera sees it smaller
    assert 85 < x1 - x0 < 100 and 110 < y1 - y0 < 130


def _head_view(centre: np.ndarray, R_head: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gray image, depth and head box of a textured ellipsoid head posed ``R_head`` at ``centre`` (ray cast)."""
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float64)
    d = np.stack([(u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy, np.ones_like(u)], -1)  # per unit depth
    o_local = R_head.T @ (-centre) / SEMI
    d_local = (d @ R_head) / SEMI
    a = (d_local ** 2).sum(-1)
    b = 2 * d_local @ o_local
    c = o_local @ o_local - 1.0
    disc = b * b - 4 * a * c
    t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    hit = np.isfinite(t)
    p = (o_local + np.where(hit, t, 0.0)[..., None] * d_local) * SEMI  # head-frame point, metres
    texture = 0.5 + 0.25 * np.sin(70 * p[..., 0] + 20 * p[..., 1]) * np.cos(50 * p[..., 1]) + 1.5 * p[..., 1]
    wall = 0.5 + 0.2 * np.sin(9 * u / RIG.fx * 3.0) * np.cos(7 * v / RIG.fy * 3.0)
    gray = np.clip(np.where(hit, texture, wall) * 255, 0, 255).astype(np.uint8)
    depth = np.where(hit, t, 3.0)
    rows, cols = np.nonzero(hit)
    return gray, depth, np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], float)


def test_a_head_facing_the_camera_looks_the_same_to_the_aim_anywhere_in_the_image():
    # The same head, facing the camera, on the axis and 25 deg to the side: the camera aimed at
    # each sees the same view, so their aimed patterns agree; the crops as the camera sees them do not.
    distance = 1.6
    on_axis = _head_view(np.array([0.0, 0.0, distance]), np.eye(3))
    ray = np.array([np.sin(np.radians(25.0)), 0.12, np.cos(np.radians(25.0))])
    ray /= np.linalg.norm(ray)
    centre = distance * ray
    side_aim = aim_rotation(RIG, (RIG.fx * ray[0] / ray[2] + RIG.cx, RIG.fy * ray[1] / ray[2] + RIG.cy))
    aside = _head_view(centre, side_aim)  # the head's frame turned as the aim: facing the camera
    aimed = [extract_pattern(g, z, box, aim=Aim.at_box(RIG, box)) for g, z, box in (on_axis, aside)]
    plain = [extract_pattern(g, z, box) for g, z, box in (on_axis, aside)]
    aimed_gap = np.abs(aimed[0] - aimed[1]).mean(axis=(1, 2))
    plain_gap = np.abs(plain[0] - plain[1]).mean(axis=(1, 2))
    assert (aimed[0][0] > 0).sum() > 500  # a head fills the pattern
    # What is left: nearest-pixel sampling, and the image's box, whose centre is not quite the
    # head's ray off the axis.
    assert np.all(aimed_gap < 0.6 * plain_gap), (aimed_gap, plain_gap)
    assert aimed_gap[0] < 0.025


def test_check_aim_names_the_choices():
    assert check_aim("head") == "head"
    with pytest.raises(ValueError, match="camera, head"):
        check_aim("ray")


def test_a_window_of_the_frame_aims_as_the_frame_does():
    window = (300, 40, 620, 300)
    box = np.array([430.0, 60.0, 530.0, 190.0])
    crop = RIG.cropped(window)
    offset = np.array([window[0], window[1]] * 2, float)
    np.testing.assert_allclose(Aim.at_box(crop, box - offset).rotation, Aim.at_box(RIG, box).rotation, atol=1e-12)
    np.testing.assert_allclose(Aim.at_box(crop, box - offset).box(box - offset), Aim.at_box(RIG, box).box(box),
                               atol=1e-9)


@pytest.mark.parametrize("point", [(319.5, 239.5), (600.0, 239.5), (319.5, 20.0), (40.0, 450.0), (500.0, 100.0)])
def test_ray_angles_are_the_turns_of_the_aimed_camera(point):
    azimuth, elevation = ray_angles(RIG, point)
    ray = aim_rotation(RIG, point)[:, 2]
    assert azimuth == pytest.approx(np.degrees(np.arctan2(ray[0], ray[2])), abs=1e-9)
    assert elevation == pytest.approx(-np.degrees(np.arcsin(ray[1])), abs=1e-9)  # above: image y points down
    assert np.sign(azimuth) == np.sign(point[0] - RIG.cx) and np.sign(elevation) == np.sign(RIG.cy - point[1])


def test_a_box_ray_is_its_centre_pixels_and_a_ray_share_comes_off_pan_and_tilt_only():
    box = (300, 200, 340, 280)  # edges: pixels 300-339 and 200-279, centre pixel (319.5, 239.5)
    assert box_ray_angles(RIG, box) == pytest.approx((0.0, 0.0), abs=1e-12)
    at_45 = (RIG.cx + RIG.fx, RIG.cy)
    assert ray_angles(RIG, at_45) == pytest.approx((45.0, 0.0))
    out = remove_ray_share([10.0, -5.0, 3.0], (20.0, -8.0), (0.5, 0.25))
    np.testing.assert_allclose(out, [0.0, -3.0, 3.0])
