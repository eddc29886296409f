"""Stereo calibration from pairs of chessboard or ChArUco images (``stereohead calibrate``).

Steps: pair the two cameras' images, find the board in each image and refine its
corners, reject views that cannot help (board not found, too blurred, the two
images not of the same moment), calibrate each camera (intrinsics with
distortion), refine both jointly with the extrinsics (``cv2.stereoCalibrate``),
rectify (``cv2.stereoRectify``) and measure what the rectification achieves: the
same board corner must land on the same row (column, for a vertical rig) in
both rectified images.

Lengths are in the unit of ``square`` (metres for a rig file).
"""

from __future__ import annotations

import glob
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from stereohead.camera.rigfile import StereoCalibration
from stereohead.errors import InputNotFoundError, UserError

__all__ = ["DISTORTION_MODELS", "Board", "BoardView", "CalibrationResult", "detect_board", "edge_width", "pair_images",
           "calibrate_stereo", "rectified_line_error"]

#: A corner is refined in a window reaching this share of the distance to its nearest neighbour:
#: well inside the corner's own four squares (on the real sample pairs 0.4 let windows catch
#: neighbouring edges; OpenCV's sample's fixed 11 px gives 0.45 px RMS there, this 0.20 px).
REFINE_WINDOW_SHARE = 0.3
#: Views whose stereo reprojection error exceeds this many times the median view's error in one
#: camera alone (and 1 px) are taken for pairs whose images were not taken at the same moment.
PAIR_MISMATCH_FACTOR = 4.0
#: Lens models: ``cv2.CALIB_*`` flags of the single-camera and stereo calibrations.
DISTORTION_MODELS = {"plumb_bob": 0, "radtan": cv2.CALIB_FIX_K3, "rational": cv2.CALIB_RATIONAL_MODEL}
#: Levenberg-Marquardt stops: the joint stereo refinement creeps (100 steps left fx 0.04 px short)
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 300, 1e-10)


@dataclass(frozen=True)
class Board:
    """A calibration board.

    Parameters
    ----------
    cols, rows : int
        Chessboard: inner corners per row and per column (``9x6``). ChArUco: squares.
    square : float
        Edge of one square (metres for a rig file).
    kind : {"chessboard", "charuco"}
    marker : float
        ChArUco marker edge (same unit; default 0.75 * square).
    dictionary : str
        ChArUco marker dictionary, a ``cv2.aruco.DICT_*`` name.
    """

    cols: int
    rows: int
    square: float
    kind: str = "chessboard"
    marker: float | None = None
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.kind not in ("chessboard", "charuco"):
            raise UserError(f"board kind must be chessboard or charuco, not {self.kind!r}")
        if self.cols < 3 or self.rows < 2:
            raise UserError(f"a {self.cols}x{self.rows} {self.kind} is too small")
        if not self.square > 0:
            raise UserError(f"square size must be positive, got {self.square}")
        if self.kind == "charuco":
            if not hasattr(cv2.aruco, self.dictionary):
                raise UserError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100, DICT_4X4_50)")
            if self.marker is not None and not (0 < self.marker < self.square):
                raise UserError(f"marker size {self.marker} must lie between 0 and the square size {self.square}")

    def charuco_board(self):
        """The OpenCV ``CharucoBoard`` of this board (marker size 0.75 of a square unless given)."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        marker = self.marker if self.marker is not None else 0.75 * self.square
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square, marker, d)

    @property
    def n_corners(self) -> int:
        """Inner corners of the whole board: ``cols * rows`` (chessboard) or ``(cols - 1) * (rows - 1)`` (ChArUco)."""
        return self.cols * self.rows if self.kind == "chessboard" else (self.cols - 1) * (self.rows - 1)

    def object_points(self) -> np.ndarray:
        """(N, 3) float32 board corners in the board's plane, in corner id order."""
        if self.kind == "charuco":
            return np.asarray(self.charuco_board().getChessboardCorners(), np.float32)
        grid = np.zeros((self.rows * self.cols, 3), np.float32)
        grid[:, :2] = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square
        return grid


@dataclass
class BoardView:
    """The board as one image shows it: corner ids and refined pixel positions, or why not."""

    found: bool
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    edge_width_px: float | None = None
    reason: str = ""


def _refine(gray: np.ndarray, corners: np.ndarray, clear: float = 1.0) -> np.ndarray:
    """CornerSubPix in a window scaled to the board's size in this image (see REFINE_WINDOW_SHARE).

    ``clear``: the share of a square's edge around a corner free of other edges (1 for a chessboard;
    for ChArUco the markers start ``(square - marker) / 2`` from the corner).
    """
    pts = corners.reshape(-1, 2).astype(np.float32)
    if len(pts) < 2:
        return pts
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    np.fill_diagonal(d, np.inf)
    half = max(2, int(REFINE_WINDOW_SHARE * clear * float(d.min(axis=1).min())))
    refined = cv2.cornerSubPix(gray, pts.reshape(-1, 1, 2).copy(), (half, half), (-1, -1),
                               (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-3))
    return refined.reshape(-1, 2)


def edge_width(gray: np.ndarray, cols: int, rows: int, corners: np.ndarray) -> float:
    """Width in pixels of the board's black-white transitions (10-90 %), the wider of the two directions.

    ``cv2.estimateChessboardSharpness`` along both axes: motion blur widens the edges across
    its direction only. A sharp board in focus measures 2-3.5 px (the real sample pairs).
    """
    pts = corners.reshape(-1, 1, 2).astype(np.float32)
    widths = [cv2.estimateChessboardSharpness(gray, (cols, rows), pts, vertical=v)[0][0] for v in (False, True)]
    return float(max(widths))


def detect_board(gray: np.ndarray, board: Board, max_edge_width: float | None = 5.0) -> BoardView:
    """Find and refine the board in a gray image; ``found=False`` with a reason when it cannot be used."""
    if board.kind == "chessboard":
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        ok, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows), flags=flags)
        if not ok:
            ok, corners = cv2.findChessboardCornersSB(gray, (board.cols, board.rows),
                                                      flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            return BoardView(False, reason="board not found")
        corners = _refine(gray, corners.reshape(-1, 2))
        ids = np.arange(len(corners), dtype=np.int32)
        grid = (board.cols, board.rows)
    else:
        detector = cv2.aruco.CharucoDetector(board.charuco_board())
        ch_corners, ch_ids, _mc, _mi = detector.detectBoard(gray)
        if ch_ids is None or len(ch_ids) < 6:
            return BoardView(False, reason="board not found")
        ids = ch_ids.ravel().astype(np.int32)
        marker = board.marker if board.marker is not None else 0.75 * board.square
        # cornerSubPix's window must stay off the markers: they begin (square - marker) / 2 from the corner
        corners = _refine(gray, ch_corners.reshape(-1, 2), clear=(board.square - marker) / board.square)
        grid = (board.cols - 1, board.rows - 1)
    view = BoardView(True, ids, corners)
    if len(ids) == grid[0] * grid[1]:  # the sharpness measure needs the whole grid in order
        order = np.argsort(ids)
        view.edge_width_px = edge_width(gray, grid[0], grid[1], corners[order])
        if max_edge_width is not None and view.edge_width_px > max_edge_width:
            view.found, view.reason = False, (f"too blurred (edges {view.edge_width_px:.1f} px wide, "
                                              f"limit {max_edge_width:g})")
    return view


def _expand(pattern: str) -> list[Path]:
    paths = sorted(Path(p) for p in glob.glob(pattern))
    if not paths and Path(pattern).is_file():
        paths = [Path(pattern)]
    return [p for p in paths if p.is_file()]


def pair_images(left: str | list, right: str | list) -> tuple[list[tuple[Path, Path]], list[dict]]:
    """Pair the two cameras' images.

    In sorted order when both lists are equally long, else by the numbers in the file
    names. Returns the pairs and the images left without a partner (as rejected views with
    reason "pair mismatch").
    """
    lefts = _expand(left) if isinstance(left, str) else [Path(p) for p in left]
    rights = _expand(right) if isinstance(right, str) else [Path(p) for p in right]
    for name, paths, given in (("left", lefts, left), ("right", rights, right)):
        if not paths:
            raise InputNotFoundError(f"no {name} images match {given!r}")
    if len(lefts) == len(rights):
        return list(zip(lefts, rights)), []

    def key(p: Path) -> str | None:
        numbers = re.findall(r"\d+", p.stem)
        return "-".join(str(int(n)) for n in numbers) if numbers else None

    by_key = {key(p): p for p in rights}
    pairs, rejected, used = [], [], set()
    for p in lefts:
        k = key(p)
        if k is not None and k in by_key:
            pairs.append((p, by_key[k]))
            used.add(k)
        else:
            rejected.append({"left": str(p), "right": None, "reason": "pair mismatch",
                             "detail": "no right image with its number"})
    for k, p in by_key.items():
        if k not in used:
            rejected.append({"left": None, "right": str(p), "reason": "pair mismatch",
                             "detail": "no left image with its number"})
    return pairs, rejected


def rectified_line_error(cal: StereoCalibration, corners1: list, corners2: list) -> np.ndarray:
    """Per corner, how far the same corner lies off one row or column in the two rectified images, pixels.

    A row for a horizontal rig, a column for a vertical one.
    """
    axis = 1 if cal.rectified_rig().orientation == "horizontal" else 0
    out = [np.abs(cal.rectify_points(a, 1)[:, axis] - cal.rectify_points(b, 2)[:, axis])
           for a, b in zip(corners1, corners2)]
    return np.concatenate(out) if out else np.zeros(0)


@dataclass
class CalibrationResult:
    """What :func:`calibrate_stereo` found: the calibration, the views used and the report's numbers."""

    calibration: StereoCalibration
    report: dict
    used: list  # (left path, right path, object points, corners left, corners right), in view order


def _read_gray(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise UserError(f"cannot read image {path}")
    return image


def _views(pairs, board: Board, max_edge_width, progress: bool):
    """Detect the board in every pair; returns usable views, rejected ones and the image size."""
    from tqdm import tqdm

    size, usable, rejected = None, [], []
    all_obj = board.object_points()
    for lp, rp in tqdm(pairs, desc="boards", unit="pair", disable=not progress):
        g1, g2 = _read_gray(lp), _read_gray(rp)
        entry = {"left": str(lp), "right": str(rp)}
        if g1.shape != g2.shape:
            rejected.append({**entry, "reason": "pair mismatch",
                             "detail": f"image sizes {g1.shape[1]}x{g1.shape[0]} and {g2.shape[1]}x{g2.shape[0]}"})
            continue
        if size is None:
            size = (g1.shape[1], g1.shape[0])
        if (g1.shape[1], g1.shape[0]) != size:
            rejected.append({**entry, "reason": "image size",
                             "detail": f"{g1.shape[1]}x{g1.shape[0]}, the first pair's is {size[0]}x{size[1]}"})
            continue
        v1, v2 = detect_board(g1, board, max_edge_width), detect_board(g2, board, max_edge_width)
        entry["edge_width_px"] = {"left": v1.edge_width_px, "right": v2.edge_width_px}
        failed = [(side, v) for side, v in (("left", v1), ("right", v2)) if not v.found]
        if failed:
            # the reason of the first failure ("too blurred" before "board not found": it says what to fix)
            failed.sort(key=lambda sv: sv[1].reason.startswith("board not found"))
            reason = failed[0][1].reason.split(" (")[0]
            detail = "; ".join(f"{side} image: {v.reason}" for side, v in failed)
            rejected.append({**entry, "reason": reason, "detail": detail})
            continue
        if board.kind == "chessboard" and np.dot(v1.corners[-1] - v1.corners[0], v2.corners[-1] - v2.corners[0]) < 0:
            # a chessboard turned by 180 degrees is the same grid, and OpenCV may start from either
            # end: number the second view's corners as the first's (the cameras see the board alike)
            v2.corners = v2.corners[::-1].copy()
        common, i1, i2 = np.intersect1d(v1.ids, v2.ids, return_indices=True)
        if len(common) < 6:
            rejected.append({**entry, "reason": "pair mismatch",
                             "detail": f"only {len(common)} board corners seen by both cameras"})
            continue
        usable.append({**entry, "obj": all_obj[common], "c1": v1.corners[i1], "c2": v2.corners[i2]})
    return usable, rejected, size


def _stereo(views, size, mono_flags):
    obj = [v["obj"] for v in views]
    c1 = [v["c1"].reshape(-1, 1, 2) for v in views]
    c2 = [v["c2"].reshape(-1, 1, 2) for v in views]
    e1, K1, D1, _r, _t, _si, _se, pv1 = cv2.calibrateCameraExtended(obj, c1, size, None, None, flags=mono_flags,
                                                                     criteria=_CRITERIA)
    e2, K2, D2, _r, _t, _si, _se, pv2 = cv2.calibrateCameraExtended(obj, c2, size, None, None, flags=mono_flags,
                                                                     criteria=_CRITERIA)
    # joint refinement of both cameras with the extrinsics, from the single-camera estimates
    rms, K1, D1, K2, D2, R, T, _E, _F, _rv, _tv, per_view = cv2.stereoCalibrateExtended(
        obj, c1, c2, K1, D1, K2, D2, size, np.eye(3), np.zeros((3, 1)),
        flags=cv2.CALIB_USE_INTRINSIC_GUESS | mono_flags, criteria=_CRITERIA)
    return {"rms": float(rms), "mono_rms": (float(e1), float(e2)), "K1": K1, "D1": D1, "K2": K2, "D2": D2,
            "R": R, "T": T.ravel(), "per_view": np.asarray(per_view, float).reshape(-1, 2),
            "mono_per_view": (np.ravel(pv1), np.ravel(pv2))}


def calibrate_stereo(left, right, board: Board, alpha: float = 0.0, max_edge_width: float | None = 5.0,
                     min_views: int = 5, mono_flags: int = 0, progress: bool = False) -> CalibrationResult:
    """Calibrate a stereo camera from image pairs of a board.

    Parameters
    ----------
    left, right : str or list of paths
        Glob patterns (or lists) of the first (reference: left, or upper) and second camera's images.
    board : Board
    alpha : float
        Rectification's free scaling (see :meth:`StereoCalibration.from_raw`).
    max_edge_width : float or None
        Views whose board edges are wider (pixels) are rejected as too blurred; None: no check.
    min_views : int
        Fewest usable pairs accepted.
    mono_flags : int
        ``cv2.CALIB_*`` flags of the camera model (0: k1 k2 p1 p2 k3).

    Raises
    ------
    ValueError
        Too few usable pairs (naming why the others were rejected); FileNotFoundError: no images.
    """
    if min_views < 3:
        raise UserError("min_views must be at least 3 (a stereo calibration needs several board poses), "
                         f"got {min_views}")
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # OpenCV's parallel sums differ in the last bits from run to run: same images, same file
    try:
        return _calibrate(left, right, board, alpha, max_edge_width, min_views, mono_flags, progress)
    finally:
        cv2.setNumThreads(threads)


def _calibrate(left, right, board, alpha, max_edge_width, min_views, mono_flags, progress) -> CalibrationResult:
    pairs, rejected = pair_images(left, right)
    views, bad, size = _views(pairs, board, max_edge_width, progress)
    rejected += bad
    while True:
        if len(views) < min_views:
            reasons: dict[str, int] = {}
            for r in rejected:
                reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
            why = ", ".join(f"{k}: {n}" for k, n in sorted(reasons.items())) or "none rejected"
            raise UserError(f"only {len(views)} usable board views in {len(views) + len(rejected)} "
                             f"({why}); at least {min_views} are needed")
        fit = _stereo(views, size, mono_flags)
        view_rms = np.sqrt((fit["per_view"] ** 2).mean(axis=1))
        # against each camera alone, which a mismatched pair does not disturb (each image is fine)
        alone = np.maximum(fit["mono_per_view"][0], fit["mono_per_view"][1])
        limit = max(PAIR_MISMATCH_FACTOR * float(np.median(alone)), 1.0)
        worst = int(np.argmax(view_rms))
        if view_rms[worst] <= limit:
            break
        v = views.pop(worst)  # one at a time: a bad pair inflates the others' errors too
        rejected.append({"left": v["left"], "right": v["right"], "reason": "pair mismatch",
                         "detail": f"stereo reprojection error {view_rms[worst]:.2f} px, over {limit:.2f} px: "
                                   "the two images do not show the board at the same moment"})
    cal = StereoCalibration.from_raw(fit["K1"], fit["D1"], fit["K2"], fit["D2"], fit["R"], fit["T"], size, alpha)
    try:
        rig = cal.rectified_rig()
    except ValueError as exc:
        raise UserError(f"{exc} (is the square size {board.square:g} the edge in metres?)") from None
    line_err = rectified_line_error(cal, [v["c1"] for v in views], [v["c2"] for v in views])
    used = []
    for k, v in enumerate(views):
        n = len(v["obj"])
        err_k = line_err[sum(len(w["obj"]) for w in views[:k]):][:n]
        used.append({"left": v["left"], "right": v["right"], "corners": n,
                     "edge_width_px": v["edge_width_px"],
                     "reprojection_rms_px": {"left": float(fit["per_view"][k, 0]),
                                             "right": float(fit["per_view"][k, 1]),
                                             "left_alone": float(fit["mono_per_view"][0][k]),
                                             "right_alone": float(fit["mono_per_view"][1][k])},
                     "rectified_row_error_px": {"mean": float(err_k.mean()), "max": float(err_k.max())}})
    report = {
        "board": {"kind": board.kind, "cols": board.cols, "rows": board.rows, "square": board.square,
                  **({"marker": board.marker, "dictionary": board.dictionary} if board.kind == "charuco" else {})},
        "image_size": list(size),
        "stereo_rms_px": fit["rms"],
        "mono_rms_px": {"left": fit["mono_rms"][0], "right": fit["mono_rms"][1]},
        "views_used": used,
        "views_rejected": rejected,
        "rectified_row_error_px": {"mean": float(line_err.mean()), "max": float(line_err.max()),
                                   "axis": "row" if rig.orientation == "horizontal" else "column"},
        "rectified_rig": rig.to_dict(),
        "baseline": float(np.linalg.norm(cal.T)),
        "alpha": alpha,
    }
    return CalibrationResult(cal, report, [(v["left"], v["right"], v["obj"], v["c1"], v["c2"]) for v in views])


def epipolar_sheet(cal: StereoCalibration, pairs: list, spacing: int = 24) -> np.ndarray:
    """An image of rectified pairs with epipolar lines.

    Side by side with rows (horizontal rig) or one above the other with columns (vertical
    rig); a corresponding point lies on one line in both.

    ``pairs``: (first image, second image) arrays of the calibration's raw size, BGR or gray.
    """
    vertical = cal.rectified_rig().orientation == "vertical"
    tiles = []
    for a, b in pairs:
        a, b = (cv2.cvtColor(x, cv2.COLOR_GRAY2BGR) if x.ndim == 2 else x for x in (a, b))
        ra, rb = cal.rectify(a, b)
        tile = np.concatenate([ra, rb], axis=0 if vertical else 1)
        for k, pos in enumerate(range(spacing // 2, tile.shape[1 if vertical else 0], spacing)):
            colour = ((0, 255, 0), (0, 128, 255), (255, 0, 255))[k % 3]
            if vertical:
                cv2.line(tile, (pos, 0), (pos, tile.shape[0] - 1), colour, 1)
            else:
                cv2.line(tile, (0, pos), (tile.shape[1] - 1, pos), colour, 1)
        tiles.append(tile)
    return np.concatenate(tiles, axis=1 if vertical else 0)


def write_report(result: CalibrationResult, out_dir: str | Path, max_pairs: int = 4) -> Path:
    """Write ``calibration.json`` (the report) and ``rectified_pairs.png`` into ``out_dir``; returns the folder.

    The image shows up to ``max_pairs`` used pairs, rectified, with epipolar lines.
    """
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    picks = np.unique(np.linspace(0, len(result.used) - 1, min(max_pairs, len(result.used))).round().astype(int))
    pairs = [(cv2.imread(str(result.used[k][0])), cv2.imread(str(result.used[k][1]))) for k in picks]
    sheet = epipolar_sheet(result.calibration, pairs)
    if not cv2.imwrite(str(out / "rectified_pairs.png"), sheet):
        raise UserError(f"cannot write {out / 'rectified_pairs.png'}")
    report = {**result.report, "rectified_pairs_png": "rectified_pairs.png",
              "rectified_pairs_shown": [result.used[k][0] for k in picks]}
    (out / "calibration.json").write_text(json.dumps(report, indent=1) + "\n")
    return out
