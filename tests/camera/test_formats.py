"""Calibration formats: samples written as the tools write them, round trips, the real pairs' calibration."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereohead.camera.calibrate import DISTORTION_MODELS, Board, calibrate_stereo
from stereohead.camera.formats import detect_format, read_calibration, write_calibration
from stereohead.camera.rigfile import StereoCalibration, load_calibration, load_rig, save_rig
from stereohead.cli import main
from stereohead.rig import StereoRig

#: The real pairs, read from ../shared/data/ beside the project root (not shipped with it)
REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "stereo-calibration"

# A Stereolabs factory file as calib.stereolabs.com serves it (values of a ZED 2i, HD section only)
ZED_CONF = """[LEFT_CAM_HD]
fx=958.245
fy=958.715
cx=651.625
cy=353.5555
k1=-0.0720847
k2=-0.00535637
p1=0.00042353
p2=2.62033e-05
k3=-0.0735599

[RIGHT_CAM_HD]
fx=956.08
fy=956.605
cx=653.05
cy=359.875
k1=-0.0701151
k2=-0.0175723
p1=0.000313971
p2=4.32652e-05
k3=-0.0535535

[STEREO]
Baseline=120.042
TY=-0.252054
TZ=0.432304
CV_HD=0.00391325
RX_HD=0.00305798
RZ_HD=0.00347634

[MISC]
Sensor_ID=0
"""

# kalibr_calibrate_cameras output for a pinhole-radtan pair
KALIBR = """cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.30512368344314034, 0.06869074995752597, -0.0007768971335288749, -0.0018077365618742228]
  distortion_model: radtan
  intrinsics: [874.7756769752957, 876.9016366753913, 988.9147013767086, 574.9147170323885]
  resolution: [1920, 1080]
  rostopic: /camera/left/image_raw
cam1:
  T_cn_cnm1:
  - [0.9998783828690954, -0.0007967376839525958, 0.015575130180209843, -0.06826569753821157]
  - [0.0008025928358794327, 0.9999996095896897, -0.0003696825565397285, 8.695548926243514e-05]
  - [-0.01557482955949466, 0.0003821380847083855, 0.9998786319622305, 0.0011080079883866683]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.30647450034075296, 0.0691, -0.0005, 0.0009]
  distortion_model: radtan
  intrinsics: [875.9, 877.6, 965.3, 561.2]
  resolution: [1920, 1080]
  rostopic: /camera/right/image_raw
"""

# camera_calibration's stereo output (ROS), left and right camera_info files
ROS_LEFT = """image_width: 640
image_height: 480
camera_name: narrow_stereo/left
camera_matrix:
  rows: 3
  cols: 3
  data: [430.2, 0, 321.5, 0, 430.9, 242.1, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.36, 0.12, 0.0004, -0.0007, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [400.0, 0, 318.0, 0, 0, 400.0, 240.5, 0, 0, 0, 1, 0]
"""
ROS_RIGHT = ROS_LEFT.replace("narrow_stereo/left", "narrow_stereo/right").replace(
    "[400.0, 0, 318.0, 0, 0, 400.0", "[400.0, 0, 318.0, -36.0, 0, 400.0").replace(
    "[430.2, 0, 321.5, 0, 430.9, 242.1", "[431.7, 0, 317.9, 0, 432.0, 239.6")

# OpenCV's FileStorage YAML, as samples/cpp/stereo_calib.cpp writes intrinsics.yml and extrinsics.yml
OPENCV_INTRINSICS = """%YAML:1.0
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.3480326845051309e+02, 0., 3.3568643204394891e+02, 0.,
       5.3480326845051309e+02, 2.4066183054066337e+02, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 8
   dt: d
   data: [ 2.9589439612375693e-01, -1.0354662043157232e+00, 0., 0., 0.,
       0., 0., -1.4896860436101846e+00 ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.3480326845051309e+02, 0., 3.3455744527912015e+02, 0.,
       5.3480326845051309e+02, 2.4205324573376600e+02, 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 8
   dt: d
   data: [ -1.6916358306948096e-01, -1.1214173641213163e-01, 0., 0., 0.,
       0., 0., -3.4940722020426803e-01 ]
"""
# (T in metres: the sample writes it in the unit of its square size, here 25 mm)
OPENCV_EXTRINSICS = """%YAML:1.0
---
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.9975845371004723e-01, 5.2938494283063256e-03,
       -2.1330949201666751e-02, -4.9128856979761017e-03,
       9.9986312402095133e-01, 1.5594410129069014e-02,
       2.1411861631602211e-02, -1.5485528120208221e-02,
       9.9965081323269163e-01 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -8.3320959319329063e-02, 9.5142138114068743e-04,
       -1.0538753137362942e-04 ]
"""


def _same(a: StereoRig, b: StereoRig, rel=1e-9) -> bool:
    return (a.width, a.height, a.orientation) == (b.width, b.height, b.orientation) and np.allclose(
        [a.fx, a.fy, a.cx, a.cy, a.baseline], [b.fx, b.fy, b.cx, b.cy, b.baseline], rtol=rel, atol=rel)


def test_zed_conf_as_stereolabs_reads_it(tmp_path):
    path = tmp_path / "SN36835247.conf"
    path.write_text(ZED_CONF)
    assert detect_format(str(path), reading=True) == "zed"
    cal, rig, _ = read_calibration(str(path))
    assert cal.image_size == (1280, 720)
    assert cal.K1[0, 0] == 958.245 and cal.K2[1, 2] == 359.875
    np.testing.assert_allclose(cal.D1, [-0.0720847, -0.00535637, 0.00042353, 2.62033e-05, -0.0735599])
    np.testing.assert_allclose(cal.T, [-0.120042, -0.000252054, 0.000432304])  # mm -> m, T = [-Baseline, TY, TZ]
    np.testing.assert_allclose(cv2.Rodrigues(cal.R)[0].ravel(), [0.00305798, 0.00391325, 0.00347634], atol=1e-12)
    assert rig.orientation == "horizontal" and rig.baseline == pytest.approx(np.linalg.norm(cal.T))
    with pytest.raises(ValueError, match="no calibration for 1920x1080; it has HD 1280x720"):
        read_calibration(str(path), resolution="1920x1080")
    # and back: a ZED file of this calibration reads as the same camera
    out = tmp_path / "SN1.conf"
    write_calibration(str(out), cal, rig)
    cal2, rig2, _ = read_calibration(str(out))
    assert _same(rig, rig2, 1e-9)
    np.testing.assert_allclose(cal2.R, cal.R, atol=1e-12)


def test_kalibr_camchain(tmp_path):
    path = tmp_path / "cams-camchain.yaml"
    path.write_text(KALIBR)
    cal, rig, fmt = read_calibration(str(path))
    assert fmt == "kalibr" and cal.image_size == (1920, 1080)
    assert (cal.K1[0, 0], cal.K1[1, 1], cal.K1[0, 2], cal.K1[1, 2]) == (874.7756769752957, 876.9016366753913,
                                                                       988.9147013767086, 574.9147170323885)
    np.testing.assert_allclose(cal.T, [-0.06826569753821157, 8.695548926243514e-05, 0.0011080079883866683])
    assert rig.baseline == pytest.approx(np.linalg.norm(cal.T)) and rig.orientation == "horizontal"
    out = tmp_path / "back-camchain.yaml"
    assert write_calibration(str(out), cal, rig) == "kalibr"
    cal2, rig2, _ = read_calibration(str(out))
    assert _same(rig, rig2)
    for key in ("K1", "D1", "K2", "D2", "R", "T"):
        np.testing.assert_allclose(getattr(cal2, key), getattr(cal, key), atol=1e-12)
    path.write_text(KALIBR.replace("camera_model: pinhole", "camera_model: omni", 1))
    with pytest.raises(ValueError, match="camera_model 'omni' is not supported"):
        read_calibration(str(path))


def test_ros_camera_info_pair_keeps_its_rectification(tmp_path):
    left, right = tmp_path / "left.yaml", tmp_path / "right.yaml"
    left.write_text(ROS_LEFT)
    right.write_text(ROS_RIGHT)
    spec = f"{left},{right}"
    cal, rig, fmt = read_calibration(spec)
    assert fmt == "ros"
    # the rectified rig is the files' projection: f 400, c (318, 240.5), Tx = -f * B
    assert _same(rig, StereoRig(640, 480, 400.0, 400.0, 318.0, 240.5, 0.09, "horizontal"))
    np.testing.assert_allclose(cal.T, [-0.09, 0, 0], atol=1e-12)
    out = f"{tmp_path / 'l2.yaml'},{tmp_path / 'r2.yaml'}"
    write_calibration(out, cal, rig)
    cal2, rig2, _ = read_calibration(out)
    assert _same(rig, rig2) and np.array_equal(cal2.P2, cal.P2)
    assert (tmp_path / "l2.yaml").read_text().startswith("image_width: 640\nimage_height: 480\ncamera_name: left\n")
    with pytest.raises(ValueError, match="one ROS camera_info file"):
        read_calibration(str(left))


def test_opencv_stereo_sample_files(tmp_path):
    intr, extr = tmp_path / "intrinsics.yml", tmp_path / "extrinsics.yml"
    intr.write_text(OPENCV_INTRINSICS)
    extr.write_text(OPENCV_EXTRINSICS)
    spec = f"{intr},{extr}"
    with pytest.raises(ValueError, match="no image size.*--resolution"):
        read_calibration(spec)
    cal, rig, fmt = read_calibration(spec, resolution="640x480")
    assert fmt == "opencv" and cal.D1.size == 8 and cal.K1[0, 2] == pytest.approx(335.68643204394891)
    assert rig.baseline == pytest.approx(np.linalg.norm(cal.T)) and rig.orientation == "horizontal"
    extr.write_text(OPENCV_EXTRINSICS.replace("-8.3320959319329063e-02", "-3.3328383727731625e+00"))  # squares
    with pytest.raises(ValueError, match="baseline 3.33.* m is outside.*in metres"):
        read_calibration(spec, resolution="640x480")
    single = tmp_path / "stereo.yml"
    write_calibration(str(single), cal, rig)
    cal2, rig2, _ = read_calibration(str(single))  # the size now travels in image_width / image_height
    assert _same(rig, rig2)
    for key in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_array_equal(getattr(cal2, key), getattr(cal, key))


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_every_format_round_trips_through_the_command(tmp_path, orientation):
    K1 = np.array([[1000.0, 0, 640.0], [0, 1001.0, 355.0], [0, 0, 1]])
    K2 = np.array([[1004.0, 0, 648.0], [0, 1003.0, 362.0], [0, 0, 1]])
    T = [-0.12, 0.001, 0.0005] if orientation == "horizontal" else [0.001, -0.12, 0.0005]
    R = cv2.Rodrigues(np.array([0.003, -0.004, 0.002]))[0]
    cal = StereoCalibration.from_raw(K1, [-0.1, 0.02, 0.001, -0.001], K2, [-0.09, 0.015, -0.0005, 0.0007],
                                     R, T, (1280, 720))
    rig = cal.rectified_rig()
    assert rig.orientation == orientation
    src = save_rig(tmp_path / "rig.json", rig, cal)
    targets = ["cal.yml", "intrinsics.yml,extrinsics.yml", "left.yaml,right.yaml", "x-camchain.yaml", "SN7.conf"]
    for k, target in enumerate(targets):
        spec = ",".join(str(tmp_path / p) for p in target.split(","))
        back = tmp_path / f"back{k}.json"
        assert main(["rig", "convert", str(src), spec]) == 0
        extra = ["--resolution", "1280x720"] if target.startswith("intrinsics") else []
        assert main(["rig", "convert", spec, str(back), *extra]) == 0
        assert _same(load_rig(back), rig), target
        back_cal = load_calibration(back)
        np.testing.assert_allclose(back_cal.T, cal.T, atol=1e-12)
        np.testing.assert_allclose(back_cal.R1, cal.R1, atol=1e-9)


def test_rectified_only_rig_and_errors(tmp_path, capsys):
    rig = StereoRig(320, 240, 300.0, 300.0, 160.2, 119.7, 0.1, "horizontal")
    src = save_rig(tmp_path / "rig.json", rig)
    assert main(["rig", "convert", str(src), str(tmp_path / "r.yml")]) == 0
    cal, rig2, _ = read_calibration(str(tmp_path / "r.yml"))
    assert _same(rig, rig2) and np.array_equal(cal.D1, np.zeros(5))
    assert main(["rig", "convert", str(src), str(tmp_path / "r.yml")]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main(["rig", "convert", str(tmp_path / "missing.conf"), str(tmp_path / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "junk.txt").write_text("hello\n")
    assert main(["rig", "convert", str(tmp_path / "junk.txt"), str(tmp_path / "x.json")]) == 2
    assert "cannot tell the calibration format" in capsys.readouterr().err
    assert main(["rig", "convert", str(src), str(tmp_path / "SN1.conf")]) == 2
    assert "ZED calibration is for" in capsys.readouterr().err


@pytest.mark.skipif(not REAL.is_dir(), reason="the real stereo-calibration pairs (../shared/data) are not here")
def test_real_pairs_calibration_survives_every_format(tmp_path):
    # radtan: Kalibr holds four coefficients, so calibrate a model every format holds
    result = calibrate_stereo(str(REAL / "left*.jpg"), str(REAL / "right*.jpg"), Board(9, 6, 0.025),
                              mono_flags=DISTORTION_MODELS["radtan"])
    assert result.report["stereo_rms_px"] <= 0.5 and len(result.report["views_used"]) == 13
    cal = result.calibration
    rig = cal.rectified_rig()
    corners1 = [c1 for _l, _r, _o, c1, _c2 in result.used]
    for target in ("a.yml", "l.yaml,r.yaml", "camchain.yaml"):
        spec = ",".join(str(tmp_path / p) for p in target.split(","))
        write_calibration(spec, cal, rig)
        cal2, rig2, _ = read_calibration(spec)
        assert _same(rig, rig2, 1e-9), target
        # the same raw corner lands on the same rectified pixel
        for c in corners1:
            np.testing.assert_allclose(cal2.rectify_points(c, 1), cal.rectify_points(c, 1), atol=1e-6)
