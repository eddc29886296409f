"""Renders through a rig file: the user's camera geometry, exactly (chessboard corners within 0.1 px)."""

import json

import cv2
import numpy as np
import pytest

from stereohead.camera.rigfile import StereoCalibration, save_rig
from stereohead.cli import main
from stereohead.data.renders import open_dataset
from stereohead.render.config import load_config
from stereohead.render.scene import Emitter, StereoScene, Surface
from stereohead.rig import StereoRig

WAVELENGTHS = np.arange(360.0, 835.0, 5.0)
FLAT = np.ones_like(WAVELENGTHS)
SQUARES = (8, 6)  # 7x5 inner corners


def _board(center, cell=0.07, tilt_deg=(12.0, -15.0)):
    """A printed chessboard with a white border of one square.

    Returns its Surface and the 3D positions of its inner corners (camera frame).
    """
    nx, ny = SQUARES[0] + 2, SQUARES[1] + 2
    R, _ = cv2.Rodrigues(np.radians([tilt_deg[0], tilt_deg[1], 5.0]))
    ex, ey = R[:, 0] * cell * nx, R[:, 1] * cell * ny
    origin = np.asarray(center, float) - ex / 2 - ey / 2
    quad = np.array([origin, origin + ex, origin + ex + ey, origin + ey], np.float32)
    texels = 32
    cells = (np.indices((ny, nx)).sum(0) % 2).astype(float)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 1.0  # the white border
    albedo = np.kron(cells, np.ones((texels, texels)))[..., None] * np.array([0.85, 0.85, 0.85]) + 0.04
    # v = 0 is the texture's bottom row: the board's y runs up the texture; square edges sit at
    # uv = k / squares either way, which is all the corners need
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    # wound so that the front face looks at the camera (-z)
    surface = Surface("board", quad, np.array([[0, 2, 1], [0, 3, 2]]), uv, albedo.astype(np.float32),
                      roughness=1.0, specular=0.0)
    i, j = np.meshgrid(np.arange(2, nx - 1), np.arange(2, ny - 1))
    corners = origin + (i.ravel()[:, None] / nx) * ex + (j.ravel()[:, None] / ny) * ey
    return surface, corners


def _found_corners(image: np.ndarray, expected: np.ndarray) -> np.ndarray:
    gray = np.clip(image.mean(-1) / np.percentile(image.mean(-1), 99) * 230, 0, 255).astype(np.uint8)
    ok, c = cv2.findChessboardCorners(gray, (SQUARES[0] - 1, SQUARES[1] - 1))
    assert ok, "the rendered board was not found"
    # the largest window inside a corner's four squares (22 px here) is the most precise
    c = cv2.cornerSubPix(gray, c, (8, 8), (-1, -1), (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-4))
    c = c.reshape(-1, 2).astype(np.float64)
    # match OpenCV's numbering to ours: each expected corner's nearest found corner
    d = np.linalg.norm(expected[:, None] - c[None], axis=2)
    assert len(set(d.argmin(1))) == len(expected)
    return c[d.argmin(1)]


@pytest.mark.mitsuba
@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_rendered_chessboard_lands_where_the_rig_projects(mi, tmp_path, orientation):
    default = load_config(resolution="320x240").rig()
    # off-centre principal point and another focal length than the default lens, from a rig file
    rig = StereoRig(320, 240, default.fx * 1.23, default.fx * 1.23, 175.37, 105.61, 0.07, orientation)
    path = save_rig(tmp_path / "rig.json", rig, StereoCalibration.from_rig(rig))
    rig = load_config(rig_file=str(path)).rig()  # the renderer's one way to its rig
    assert abs(rig.fx - default.fx) > 10 and abs(rig.cx - (rig.width - 1) / 2) > 10

    surface, corners = _board([0.03, -0.02, 1.1])
    scene = StereoScene(mi, rig, [surface], 1, WAVELENGTHS, max_depth=2)
    second = np.eye(4)
    second[:3, 3] = rig.second_camera_offset
    scene.update_cameras(np.eye(4), second)
    lamp = np.diag([1.5, 1.5, 1.0, 1.0])
    lamp[:3, 3] = [0.0, 0.0, -0.6]
    scene.update_lights([Emitter(lamp, "flat", WAVELENGTHS, FLAT, 1.0)])
    scene.commit()
    left, right = scene.render(seed=0, spp=64)

    expected_left = rig.project(corners)
    expected_right = rig.project(corners - rig.second_camera_offset)
    for image, expected in ((left, expected_left), (right, expected_right)):
        err = _found_corners(image, expected) - expected
        assert np.abs(err).max() < 0.1, np.abs(err).max()
        assert np.abs(err.mean(0)).max() < 0.03  # no offset: OpenCV's pixel centres, the rig's cx, cy


@pytest.mark.mitsuba
def test_render_command_with_a_rig_records_it(mi, tmp_path, capsys):
    rig = StereoRig(72, 56, 70.0, 70.0, 38.2, 25.9, 0.12, "horizontal")
    cal = StereoCalibration.from_raw(np.array([[74.0, 0, 37.0], [0, 74.3, 27.5], [0, 0, 1]]),
                                     [-0.2, 0.05, 0, 0, 0], np.array([[75.0, 0, 35.5], [0, 75.1, 28.0], [0, 0, 1]]),
                                     [-0.21, 0.04, 0, 0, 0], np.eye(3), [-0.12, 0, 0], (72, 56))
    rig = cal.rectified_rig()
    path = save_rig(tmp_path / "rig.json", rig, cal)
    out = tmp_path / "ds"
    code = main(["render", "--n", "2", "--out", str(out), "--rig", str(path), "--spp", "4", "--head-detail", "test",
                 "--quiet"])
    assert code == 0, capsys.readouterr().err
    ds = open_dataset(out)
    assert ds.rig == rig
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["rig_file_content"]["calibration"]["K1"] == cal.K1.tolist()
    assert manifest["settings"]["resolution"] == [72, 56] and manifest["settings"]["focal_length_mm"] is None
    s = ds[0]
    assert s.left.shape == (56, 72, 3)
    np.testing.assert_allclose(s.landmarks_2d, rig.project(s.landmarks_3d), atol=1e-3)
    # a geometry flag that contradicts the rig file is an error, before anything is written
    code = main(["render", "--n", "2", "--out", str(tmp_path / "other"), "--rig", str(path), "--resolution",
                 "320x240", "--quiet"])
    assert code == 2 and "drop the resolution setting" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()


def test_rig_file_errors_are_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="rig file .* does not exist"):
        load_config(rig_file=str(tmp_path / "none.json"))
    path = save_rig(tmp_path / "rig.json", StereoRig(320, 240, 300.0, 310.0, 160.0, 120.0, 0.1))
    with pytest.raises(ValueError, match="square pixels"):
        load_config(rig_file=str(path))


def test_orbit_shows_the_same_scene_through_a_second_rig(render_small, tmp_path):
    """--orbit moves only the rig about the head: landmarks stay in the world, labels follow the rig."""
    from stereohead.data.renders import open_dataset
    from stereohead.heads.assemble import LANDMARK_NAMES
    from stereohead.pose import pose_to_matrix

    common = {"scenario": "desk", "n": 3, "sampler": "random", "seed": 4}
    a = open_dataset(render_small(tmp_path / "a", **common))
    b = open_dataset(render_small(tmp_path / "b", orbit=20.0, **common))
    for i in range(3):
        sa, sb = a[i], b[i]
        Ta, Tb = np.asarray(sa.meta["camera_to_world"]), np.asarray(sb.meta["camera_to_world"])
        # the same head in the world, seen from a camera 20 deg further round it
        world_a = sa.landmarks_3d @ Ta[:3, :3].T + Ta[:3, 3]
        world_b = sb.landmarks_3d @ Tb[:3, :3].T + Tb[:3, 3]
        np.testing.assert_allclose(world_a, world_b, atol=1e-4)
        head = world_a[LANDMARK_NAMES.index("head_centre")]  # the orbit's centre
        assert abs(np.linalg.norm(Ta[:2, 3] - head[:2]) - np.linalg.norm(Tb[:2, 3] - head[:2])) < 1e-4
        R_ba = Tb[:3, :3].T @ Ta[:3, :3]
        assert np.degrees(np.arccos((np.trace(R_ba) - 1) / 2)) == pytest.approx(20.0, abs=1e-3)
        # the pose labels differ by exactly the rigs' relative rotation
        rel = pose_to_matrix(*sb.pose) @ pose_to_matrix(*sa.pose).T
        assert np.degrees(np.arccos(np.clip((np.trace(rel @ R_ba.T) - 1) / 2, -1, 1))) < 0.1
        assert sb.meta["orbit_deg"] == 20.0 and "orbit_deg" not in sa.meta
        assert sa.lighting == sb.lighting and sa.identity == sb.identity
