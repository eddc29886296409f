"""Stereo calibration: synthetic boards seen through a known camera, and the real sample pairs."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereohead.camera.calibrate import Board, calibrate_stereo, detect_board, pair_images
from stereohead.camera.rigfile import load_calibration, load_rig
from stereohead.cli import main

#: The real pairs, read from ../shared/data/ beside the project root (not shipped with it)
REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "stereo-calibration"

SIZE = (480, 360)
TEX_PER_UNIT = 40 / 0.03  # texture pixels per metre: 40 per 3 cm square


def _camera(orientation):
    K1 = np.array([[400.0, 0, 236.0], [0, 401.0, 183.0], [0, 0, 1]])
    K2 = np.array([[404.0, 0, 243.0], [0, 403.5, 177.0], [0, 0, 1]])
    D1 = np.array([-0.12, 0.03, 0.0005, -0.0004, 0.0])
    D2 = np.array([-0.10, 0.02, -0.0003, 0.0002, 0.0])
    R, _ = cv2.Rodrigues(np.array([0.004, -0.012, 0.003]))
    T = np.array([-0.06, 0.0005, 0.0003]) if orientation == "horizontal" else np.array([0.0005, -0.06, 0.0003])
    return (K1, D1), (K2, D2), R, T


def _texture(board: Board):
    """The board's printout and the map from board coordinates (metres) to its pixels."""
    margin = 30
    if board.kind == "charuco":
        w = int(round(board.cols * board.square * TEX_PER_UNIT))
        h = int(round(board.rows * board.square * TEX_PER_UNIT))
        img = board.charuco_board().generateImage((w + 2 * margin, h + 2 * margin), marginSize=margin)
        offset = margin
    else:
        sq = int(round(board.square * TEX_PER_UNIT))
        cells = np.indices((board.rows + 1, board.cols + 1)).sum(0) % 2
        img = np.kron(1 - cells, np.ones((sq, sq))).astype(np.uint8) * 255
        img = cv2.copyMakeBorder(img, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)
        offset = margin + sq  # the first inner corner is one square in
    img = cv2.GaussianBlur(img, (0, 0), 1.0)  # the printout sampled at about 2 texels per image pixel
    return img.astype(np.float32), offset


_RAYS: dict = {}


def _rays(K, D) -> np.ndarray:
    """(H*W, 3) viewing rays of the pixel centres of a camera with distortion (cached per camera)."""
    key = (np.asarray(K).tobytes(), np.asarray(D).tobytes())
    if key not in _RAYS:
        w, h = SIZE
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pix = np.stack([u.ravel(), v.ravel()], -1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        xy = cv2.undistortPointsIter(pix, K, D, None, None, criteria).reshape(-1, 2)
        _RAYS[key] = np.concatenate([xy, np.ones((len(xy), 1))], 1)
    return _RAYS[key]


def _render(texture, offset, K, D, R_board, t_board, rng):
    """The camera's image of the board at pose (R_board, t_board) in the camera frame, with sensor noise."""
    w, h = SIZE
    d = _rays(K, D)
    n = R_board[:, 2]
    s = (t_board @ n) / (d @ n)
    local = (s[:, None] * d - t_board) @ R_board  # board frame
    mx = (local[:, 0] * TEX_PER_UNIT + offset - 0.5).reshape(h, w).astype(np.float32)
    my = (local[:, 1] * TEX_PER_UNIT + offset - 0.5).reshape(h, w).astype(np.float32)
    img = cv2.remap(texture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128)
    img = img * 0.8 + 20 + rng.normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _views(tmp_path, board, orientation="horizontal", n=9, seed=0):
    (K1, D1), (K2, D2), R, T = _camera(orientation)
    texture, offset = _texture(board)
    rng = np.random.default_rng(seed)
    centre = board.object_points()[:, :2].mean(0)
    for k in range(n):
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
        Rb, _ = cv2.Rodrigues(rvec)
        target = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.6)])
        tb = target - Rb @ np.array([centre[0], centre[1], 0.0])
        for side, (K, D), (Rc, tc) in (("left", (K1, D1), (np.eye(3), np.zeros(3))), ("right", (K2, D2), (R, T))):
            img = _render(texture, offset, K, D, Rc @ Rb, Rc @ tb + tc, rng)
            cv2.imwrite(str(tmp_path / f"{side}{k:02d}.png"), img)
    return (K1, D1), (K2, D2), R, T


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_synthetic_chessboard_recovers_the_camera(tmp_path, orientation):
    board = Board(9, 6, 0.03)
    (K1, _), (K2, _), R, T = _views(tmp_path, board, orientation)
    result = calibrate_stereo(str(tmp_path / "left*.png"), str(tmp_path / "right*.png"), board)
    cal, rep = result.calibration, result.report
    assert len(rep["views_used"]) == 9 and rep["views_rejected"] == []
    assert rep["stereo_rms_px"] < 0.3
    np.testing.assert_allclose(cal.K1, K1, rtol=0.01, atol=1.5)
    np.testing.assert_allclose(cal.K2, K2, rtol=0.01, atol=1.5)
    np.testing.assert_allclose(cal.T, T, atol=0.001)
    rig = cal.rectified_rig()
    assert rig.orientation == orientation
    assert rig.baseline == pytest.approx(np.linalg.norm(T), rel=0.01)
    assert rep["rectified_row_error_px"]["axis"] == ("row" if orientation == "horizontal" else "column")
    assert rep["rectified_row_error_px"]["mean"] < 0.1


def test_synthetic_charuco_through_the_command(tmp_path):
    board = Board(7, 5, 0.045, kind="charuco", marker=0.03)
    (K1, _), _, _, T = _views(tmp_path, board, n=8, seed=3)
    assert main(["calibrate", "--left", str(tmp_path / "left*.png"), "--right", str(tmp_path / "right*.png"),
                 "--charuco", "--board", "7x5", "--square", "0.045", "--marker", "0.03", "--dictionary",
                 "DICT_5X5_100", "--out", str(tmp_path / "rig.json"), "--report", str(tmp_path / "rep"),
                 "--quiet"]) == 0
    rep = json.loads((tmp_path / "rep" / "calibration.json").read_text())
    assert len(rep["views_used"]) == 8 and rep["board"]["kind"] == "charuco"
    assert rep["stereo_rms_px"] < 0.3
    cal = load_calibration(tmp_path / "rig.json")
    np.testing.assert_allclose(cal.K1, K1, rtol=0.01, atol=1.5)
    assert load_rig(tmp_path / "rig.json").baseline == pytest.approx(np.linalg.norm(T), rel=0.01)


def test_bad_views_are_rejected_with_their_reason(tmp_path):
    board = Board(9, 6, 0.03)
    _views(tmp_path, board, n=10, seed=1)
    blurred = cv2.GaussianBlur(cv2.imread(str(tmp_path / "left03.png")), (0, 0), 3.0)
    cv2.imwrite(str(tmp_path / "left03.png"), blurred)
    cv2.imwrite(str(tmp_path / "right05.png"), np.full((SIZE[1], SIZE[0]), 128, np.uint8))  # no board
    # pair 07 gets another moment's right image
    (tmp_path / "right07.png").write_bytes((tmp_path / "right08.png").read_bytes())
    (tmp_path / "left09.png").unlink()  # right09 has no partner
    result = calibrate_stereo(str(tmp_path / "left*.png"), str(tmp_path / "right*.png"), board)
    rejected = {(Path(r["left"]).name if r["left"] else None, Path(r["right"]).name if r["right"] else None):
                r["reason"] for r in result.report["views_rejected"]}
    assert rejected == {("left03.png", "right03.png"): "too blurred", ("left05.png", "right05.png"): "board not found",
                        ("left07.png", "right07.png"): "pair mismatch", (None, "right09.png"): "pair mismatch"}
    assert len(result.report["views_used"]) == 6
    assert result.report["stereo_rms_px"] < 0.3
    with pytest.raises(ValueError, match=r"only 6 usable board views in 10 .*too blurred: 1.*at least 7"):
        calibrate_stereo(str(tmp_path / "left*.png"), str(tmp_path / "right*.png"), board, min_views=7)


def test_detect_board_reports_sharpness():
    board = Board(9, 6, 0.03)
    texture, offset = _texture(board)
    K = np.array([[400.0, 0, 240], [0, 400, 180], [0, 0, 1]])
    img = _render(texture, offset, K, np.zeros(5), np.eye(3), np.array([-0.12, -0.075, 0.5]), np.random.default_rng(0))
    view = detect_board(img, board)
    assert view.found and len(view.corners) == 54 and view.edge_width_px < 5
    proj, _ = cv2.projectPoints(board.object_points(), np.zeros(3), np.array([-0.12, -0.075, 0.5]), K, np.zeros(5))
    proj = proj.reshape(-1, 2)
    if np.dot(view.corners[-1] - view.corners[0], proj[-1] - proj[0]) < 0:
        proj = proj[::-1]  # OpenCV numbers a 180-degree symmetric grid from either end
    assert np.abs(view.corners - proj).max() < 0.1  # refined to a small fraction of a pixel


def test_pairing_and_missing_images(tmp_path):
    for name in ("l1.png", "l2.png", "l3.png", "r1.png", "r3.png"):
        (tmp_path / name).write_bytes(b"")
    pairs, unpaired = pair_images(str(tmp_path / "l*.png"), str(tmp_path / "r*.png"))
    assert [(a.name, b.name) for a, b in pairs] == [("l1.png", "r1.png"), ("l3.png", "r3.png")]
    assert [(u["left"] and Path(u["left"]).name, u["reason"]) for u in unpaired] == [("l2.png", "pair mismatch")]
    with pytest.raises(FileNotFoundError, match="no right images match"):
        pair_images(str(tmp_path / "l*.png"), str(tmp_path / "x*.png"))


@pytest.mark.skipif(not REAL.is_dir(), reason="the real stereo-calibration pairs (../shared/data) are not here")
def test_real_pairs_through_the_command(tmp_path, capsys):
    rig_path, report = tmp_path / "rig.json", tmp_path / "report"
    code = main(["calibrate", "--left", str(REAL / "left*.jpg"), "--right", str(REAL / "right*.jpg"),
                 "--board", "9x6", "--square", "0.025", "--out", str(rig_path), "--report", str(report), "--quiet"])
    assert code == 0
    rep = json.loads((report / "calibration.json").read_text())
    assert len(rep["views_used"]) == 13 and rep["views_rejected"] == []
    assert rep["stereo_rms_px"] <= 0.5
    assert rep["rectified_row_error_px"]["mean"] <= 0.5
    assert rep["rectified_row_error_px"]["max"] < 1.0
    assert (report / "rectified_pairs.png").stat().st_size > 0
    rig = load_rig(rig_path)
    assert rig.orientation == "horizontal" and (rig.width, rig.height) == (640, 480)
    # the README's figures of plain OpenCV: fx about 536 / 542 px, baseline 3.34 squares
    cal = load_calibration(rig_path)
    assert 525 < cal.K1[0, 0] < 545 and 525 < cal.K2[0, 0] < 550
    assert np.linalg.norm(cal.T) / 0.025 == pytest.approx(3.34, abs=0.05)
    # calibrating again into the same file is refused without --overwrite, and the file is kept
    before = rig_path.read_bytes()
    assert main(["calibrate", "--left", str(REAL / "left*.jpg"), "--right", str(REAL / "right*.jpg"),
                 "--square", "0.025", "--out", str(rig_path), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err and rig_path.read_bytes() == before


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_rectify_command_aligns_the_pairs(tmp_path, orientation):
    board = Board(9, 6, 0.03)
    raw = tmp_path / "raw"
    raw.mkdir()
    _views(raw, board, orientation, n=7, seed=2)
    rig_path = tmp_path / "rig.json"
    assert main(["calibrate", "--left", str(raw / "left*.png"), "--right", str(raw / "right*.png"),
                 "--square", "0.03", "--out", str(rig_path), "--quiet"]) == 0
    out = tmp_path / "rect"
    assert main(["rectify", "--rig", str(rig_path), "--left", str(raw / "left*.png"), "--right",
                 str(raw / "right*.png"), "--out", str(out), "--quiet"]) == 0
    rig = load_rig(out / "rig.json")
    assert rig == load_rig(rig_path) and load_calibration(out / "rig.json") is None
    axis = 1 if orientation == "horizontal" else 0  # rows line up, or columns for a vertical rig
    for k in range(7):
        a, b = (detect_board(cv2.imread(str(out / side / f"{side}{k:02d}.png"), cv2.IMREAD_GRAYSCALE), board)
                for side in ("left", "right"))
        assert a.found and b.found
        ca, cb = a.corners, b.corners
        if np.dot(ca[-1] - ca[0], cb[-1] - cb[0]) < 0:
            cb = cb[::-1]
        assert np.abs(ca[:, axis] - cb[:, axis]).max() < 0.3
        assert (ca[:, 1 - axis] - cb[:, 1 - axis]).min() > 0  # the disparity is positive: x_second < x_first
    assert main(["rectify", "--rig", str(out / "rig.json"), "--left", str(raw / "left*.png"), "--right",
                 str(raw / "right*.png"), "--out", str(tmp_path / "again"), "--quiet"]) == 2
