"""A rectified rig cropped and scaled: the small rig projects where the resized images show the point."""

import cv2
import numpy as np
import pytest

from stereohead.camera.resize import PairResize, load_resize, resize_rig, trim_black
from stereohead.camera.rigfile import load_rig
from stereohead.cli import main
from stereohead.rig import StereoRig

BIG = StereoRig(2048, 1024, 1550.0, 1550.0, 1040.3, 500.7, 0.115)


def _spot(rig: StereoRig, uv: np.ndarray) -> np.ndarray:
    """An image of a small Gaussian spot centred at ``uv`` (pixel centres at integers)."""
    v, u = np.mgrid[0:rig.height, 0:rig.width].astype(np.float64)
    return np.exp(-((u - uv[0]) ** 2 + (v - uv[1]) ** 2) / (2 * 6.0 ** 2)).astype(np.float32)


def _centroid(image: np.ndarray) -> np.ndarray:
    v, u = np.mgrid[0:image.shape[0], 0:image.shape[1]].astype(np.float64)
    w = image.astype(np.float64)
    return np.array([(u * w).sum() / w.sum(), (v * w).sum() / w.sum()])


@pytest.mark.parametrize("crop,scale", [(None, 0.25), ((300, 40, 1800, 1000), 0.3), ((600, 200, 1700, 900), 1.0)])
def test_the_small_rig_projects_where_the_resized_image_shows_the_point(crop, scale):
    small, resize = resize_rig(BIG, scale=scale, crop=crop)
    assert (small.width, small.height) == resize.size and small.fx == small.fy == pytest.approx(1550.0 * scale)
    assert small.baseline == BIG.baseline
    point = np.array([[0.05, -0.03, 0.6]])  # a head's point 0.6 m in front of the camera
    seen = _centroid(resize.apply(_spot(BIG, BIG.project(point)[0])))
    assert np.allclose(seen, small.project(point)[0], atol=0.05)
    # the same disparity in metres: depth is unchanged by the resize
    assert small.disparity_to_depth(float(small.depth_to_disparity(0.6))) == pytest.approx(0.6)


def test_trim_black_drops_the_borders_a_rectification_leaves():
    left = np.full((1024, 2048), 120, np.uint8)
    right = left.copy()
    left[:, :250] = 0
    left[:30] = 0
    right[:, 1900:] = 0
    right[:30] = 0
    left[600:604, 800:804] = 0  # a dark speck inside is not a border
    assert trim_black(left, right) == (0, 30, 2048, 1024)  # either image sees every column
    right[:, :250] = 0
    left[:, 1900:] = 0
    assert trim_black(left, right) == (250, 30, 1900, 1024)
    with pytest.raises(ValueError, match="black"):
        trim_black(np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8))


def test_resize_rejects_what_does_not_fit():
    with pytest.raises(ValueError, match="inside the 2048x1024"):
        PairResize((2048, 1024), (0, 0, 3000, 1024), 0.5)
    with pytest.raises(ValueError, match="too small"):
        PairResize((2048, 1024), (0, 0, 2048, 1024), 0.005)
    with pytest.raises(ValueError, match="a scale or a width"):
        resize_rig(BIG)
    with pytest.raises(ValueError, match="takes 2048x1024"):
        PairResize((2048, 1024), (0, 0, 2048, 1024), 0.25).apply(np.zeros((10, 10), np.uint8))


def test_rig_make_resize_and_resize_pairs_commands(tmp_path, capsys):
    big, small = tmp_path / "big.json", tmp_path / "small.json"
    assert main(["rig", "make", str(big), "--size", "2048x1024", "--focal", "1550", "--baseline", "0.115"]) == 0
    assert load_rig(big) == StereoRig(2048, 1024, 1550.0, 1550.0, 1023.5, 511.5, 0.115)
    left = np.full((1024, 2048, 3), 90, np.uint8)
    left[:, :300] = 0
    right = left.copy()
    for side, image in (("L", left), ("R", right)):
        (tmp_path / side).mkdir()
        cv2.imwrite(str(tmp_path / side / "f001.png"), image)
    pair = f"{tmp_path}/L/f001.png,{tmp_path}/R/f001.png"
    assert main(["rig", "resize", str(big), str(small), "--width", "437", "--trim-black", pair]) == 0
    resize = load_resize(small)
    assert resize.crop == (300, 0, 2048, 1024) and resize.size == (437, 256)
    assert main(["resize", "--rig", str(small), "--left", f"{tmp_path}/L/*.png", "--right", f"{tmp_path}/R/*.png",
                 "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = cv2.imread(str(tmp_path / "out" / "left" / "f001.png"))
    assert out.shape == (256, 437, 3) and out.min() == 90
    assert load_rig(tmp_path / "out" / "rig.json") == load_rig(small)
    # a rig without a recorded resize, and images of another size: one line each
    capsys.readouterr()
    assert main(["resize", "--rig", str(big), "--left", f"{tmp_path}/L/*.png", "--right", f"{tmp_path}/R/*.png",
                 "--out", str(tmp_path / "o2")]) == 2
    assert "records no resize" in capsys.readouterr().err
    assert main(["rig", "resize", str(small), str(tmp_path / "x.json"), "--scale", "0.5"]) == 2
    assert "resized rig already" in capsys.readouterr().err
