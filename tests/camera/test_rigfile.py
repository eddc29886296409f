"""Rig files: round trips, rectification geometry and clear errors."""

import json

import cv2
import numpy as np
import pytest

from stereohead.camera.rigfile import StereoCalibration, load_calibration, load_rig, rig_from_projections, save_rig
from stereohead.rig import StereoRig


def _raw_calibration(orientation="horizontal", alpha=0.0) -> StereoCalibration:
    """A plausible real camera: distortion, different intrinsics, a slightly rotated second camera."""
    K1 = np.array([[530.0, 0, 322.0], [0, 531.0, 245.0], [0, 0, 1]])
    K2 = np.array([[538.0, 0, 318.0], [0, 537.0, 236.0], [0, 0, 1]])
    D1 = np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])
    D2 = np.array([-0.27, 0.08, -0.0008, 0.0003, 0.0])
    R, _ = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))
    T = np.array([-0.085, 0.001, 0.0008]) if orientation == "horizontal" else np.array([0.001, -0.085, 0.0008])
    return StereoCalibration.from_raw(K1, D1, K2, D2, R, T, (640, 480), alpha=alpha)


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_round_trip_with_calibration(tmp_path, orientation):
    cal = _raw_calibration(orientation)
    rig = cal.rectified_rig()
    assert rig.orientation == orientation
    assert rig.baseline == pytest.approx(np.linalg.norm(cal.T), rel=1e-9)
    path = save_rig(tmp_path / "rig.json", rig, cal)
    assert load_rig(path) == rig
    back = load_calibration(path)
    for key in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_array_equal(getattr(back, key), getattr(cal, key))
    assert back.image_size == (640, 480)


def test_round_trip_rectified_only(tmp_path):
    rig = StereoRig(320, 240, 300.0, 300.0, 150.3, 110.7, 0.12, "vertical")
    path = save_rig(tmp_path / "rig.json", rig)
    assert load_rig(path) == rig
    assert load_calibration(path) is None
    doc = json.loads(path.read_text())
    assert doc["format"] == "stereohead-rig" and doc["version"] == 1 and "calibration" not in doc


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_from_rig_matches_opencv_rectify(orientation):
    rig = StereoRig.from_fov(320, 240, baseline=0.1, orientation=orientation)
    exact = StereoCalibration.from_rig(rig)
    assert exact.rectified_rig() == rig
    cal = rig.opencv_calibration()
    opencv = StereoCalibration.from_raw(cal["K1"], cal["D1"], cal["K2"], cal["D2"], cal["R"], cal["T"], (320, 240))
    for key in ("R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_allclose(getattr(exact, key), getattr(opencv, key), atol=1e-9)


def test_rectification_puts_corresponding_points_on_one_row():
    cal = _raw_calibration()
    rig = cal.rectified_rig()
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.4, 0.4, 50), rng.uniform(1.0, 3.0, 50)])
    rvec, _ = cv2.Rodrigues(cal.R)
    raw1, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cal.K1, cal.D1)
    raw2, _ = cv2.projectPoints(X, rvec, cal.T, cal.K2, cal.D2)
    p1, p2 = cal.rectify_points(raw1.reshape(-1, 2), 1), cal.rectify_points(raw2.reshape(-1, 2), 2)
    np.testing.assert_allclose(p1[:, 1], p2[:, 1], atol=1e-3)  # same row
    # and the disparity is the rig's, from the depth in the rectified (rotated) frame
    z_rect = (X @ cal.R1.T)[:, 2]
    np.testing.assert_allclose(p1[:, 0] - p2[:, 0], rig.depth_to_disparity(z_rect), rtol=1e-4)


def test_rectify_maps_a_pair_and_checks_its_size():
    cal = _raw_calibration()
    img = np.zeros((480, 640, 3), np.uint8)
    img[200:280, 280:360] = 255
    a, b = cal.rectify(img, img)
    assert a.shape == b.shape == img.shape and a.dtype == np.uint8 and a.any()
    with pytest.raises(ValueError, match="640x480"):
        cal.rectify(img[:240], img)


def test_swapped_cameras_are_refused():
    cal = _raw_calibration()
    P2 = cal.P2.copy()
    P2[0, 3] = -P2[0, 3]
    with pytest.raises(ValueError, match="swap the two cameras"):
        rig_from_projections(cal.P1, P2, (640, 480))


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_rig(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("M1: [1, 2]\n")
    with pytest.raises(ValueError, match="not JSON"):
        load_rig(bad)
    bad.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ValueError, match="not a stereohead rig file"):
        load_rig(bad)
    bad.write_text(json.dumps({"format": "stereohead-rig", "version": 7, "rectified": {}}))
    with pytest.raises(ValueError, match="version 7"):
        load_rig(bad)
    bad.write_text(json.dumps({"format": "stereohead-rig", "version": 1}))
    with pytest.raises(ValueError, match="lacks the key 'rectified'"):
        load_rig(bad)
    bad.write_text(json.dumps({"format": "stereohead-rig", "version": 1, "rectified": {"width": 320}}))
    with pytest.raises(ValueError, match="lacks key.*height"):
        load_rig(bad)

    cal = _raw_calibration()
    good = save_rig(tmp_path / "good.json", cal.rectified_rig(), cal)
    doc = json.loads(good.read_text())
    del doc["calibration"]["Q"]
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="lacks key.*Q"):
        load_calibration(bad)
    doc = json.loads(good.read_text())
    doc["calibration"]["K1"] = [1, 2, 3]
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="K1 must be 3x3"):
        load_rig(bad)
    doc = json.loads(good.read_text())
    doc["rectified"]["fx"] *= 1.1
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="disagrees"):
        load_rig(bad)
    with pytest.raises(ValueError, match="not the calibration's rectified rig"):
        save_rig(tmp_path / "x.json", StereoRig.from_fov(640, 480), cal)
    assert not (tmp_path / "x.json").exists()
