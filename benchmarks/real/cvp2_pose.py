r"""One real labelled head pose: the CVP2 pair's hand-labelled facial points, triangulated.

Usage::

    python benchmarks/real/cvp2_pose.py --sources SNAPSHOTS --out REAL [--model M] [--width 640]

alexcwu1121/CVP2 holds one 2048x1536 stereo pair of a face, 48 known 3-D points of a two-plane
calibration object with their pixels in each camera, and 30 facial points marked by hand in both
views (eyebrows 1-6, nose 7-10, the eyes 11-16 and 17-22, the mouth 23-30). Each camera is
calibrated from the 48 points by the direct linear transform (no lens distortion: the source
models none), the facial points are triangulated, and the head's frame is taken from them: x from
the image-left eye's centre to the image-right one's, y down the face, from the eyes' midpoint
towards the mouth, orthogonal to x; z = x cross y, away from the camera (the
:mod:`stereohead.pose` head frame). Its rotation in the rectified left camera is the labelled pose,
to within how far the eyes-to-mouth line leans from the rendered heads' vertical (a few degrees of
tilt).

The pair, rectified and brought to ``--width`` pixels, goes through the full estimator (the band
0.4-1.5 m) where its baseline allows (the two cameras stand far apart: at 640 px the search range
a face 0.7 m away needs is wider than the image); printed are the labelled and the estimated
angles, the eyes' distance (a check of the units: the 3-D points are taken as centimetres) and the
head's distance. ``REAL/cvp2-face/`` gets
the rectified pair and its rig; the rig file of the raw calibration is
``benchmarks/real/rigs/cvp2-face.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from prepare import RECTIFY_ALPHA, RIGS, _copy, _head, _source  # noqa: E402

REPO, COMMIT = "alexcwu1121/CVP2", "67490c667aabfa3273db629b6df081b7920dd922"
#: Units of the calibration object's 3-D points, metres (centimetres: the eyes come out 6-7 apart).
UNIT_M = 0.01
BAND = (0.4, 1.5)
LEFT_EYE, RIGHT_EYE, MOUTH = range(10, 16), range(16, 22), range(22, 30)


def _table(path: Path) -> np.ndarray:
    """Rows of a whitespace table, the first column (a point number) dropped."""
    return np.loadtxt(path)[:, 1:]


def dlt(points3d: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """The 3x4 projection matrix that maps ``points3d`` (N, 3) to ``pixels`` (N, 2), normalised DLT."""
    def normaliser(x):
        mean = x.mean(axis=0)
        scale = np.sqrt(x.shape[1]) / np.mean(np.linalg.norm(x - mean, axis=1))
        T = np.eye(x.shape[1] + 1)
        T[:-1, :-1] *= scale
        T[:-1, -1] = -scale * mean
        return T

    T2, T3 = normaliser(pixels), normaliser(points3d)
    X = (T3 @ np.c_[points3d, np.ones(len(points3d))].T).T
    u = (T2 @ np.c_[pixels, np.ones(len(pixels))].T).T
    rows = []
    for Xi, (x, y, _) in zip(X, u):
        rows.append(np.r_[np.zeros(4), -Xi, y * Xi])
        rows.append(np.r_[Xi, np.zeros(4), -x * Xi])
    P = np.linalg.svd(np.asarray(rows))[2][-1].reshape(3, 4)
    return np.linalg.inv(T2) @ P @ T3


def decompose(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K, R, t`` (world to camera, ``x = K (R X + t)``) of a projection matrix."""
    K, R, C = cv2.decomposeProjectionMatrix(P)[:3]
    K = K / K[2, 2]
    C = (C[:3] / C[3]).ravel()
    return K, R, -R @ C


def head_rotation(points: np.ndarray) -> np.ndarray:
    """The head frame (columns x, y, z in the frame of ``points``) of the 30 facial points."""
    left, right = points[list(LEFT_EYE)].mean(0), points[list(RIGHT_EYE)].mean(0)
    x = right - left
    x /= np.linalg.norm(x)
    down = points[list(MOUTH)].mean(0) - (left + right) / 2
    y = down - (down @ x) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def main(argv=None) -> int:
    from stereohead import Estimator, StereoCalibration, matrix_to_pose, resize_rig, save_rig

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sources", required=True, type=Path, help="folder of the repositories' snapshots")
    p.add_argument("--out", required=True, type=Path, help="folder for the recording (outside the project)")
    p.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--width", type=int, default=640, help="width the rectified pair is brought to")
    p.add_argument("--json", type=Path, help="write the figures")
    args = p.parse_args(argv)
    kind, where = _source(args.sources, REPO)
    if _head(kind, where) != COMMIT:
        raise SystemExit(f"cvp2_pose: the snapshot of {REPO} is at {_head(kind, where)[:12]}, not {COMMIT[:12]}")
    folder = args.out / "cvp2-face"
    raw = {name: _copy(kind, where, [path], folder / "raw" / name)[0] for name, path in (
        ("points3d", "calibration/pts_3D.txt"), ("cal_left", "calibration/pts_2D_left.txt"),
        ("cal_right", "calibration/pts_2D_right.txt"), ("face_left", "faceimage/pts_left.txt"),
        ("face_right", "faceimage/pts_right.txt"), ("left", "faceimage/left_face.jpg"),
        ("right", "faceimage/right_face.jpg"))}
    world = _table(raw["points3d"]) * UNIT_M
    # The repository's "right" camera stands left of its "left" one (seen from the cameras): it is
    # this package's reference (left) camera.
    P1, P2 = dlt(world, _table(raw["cal_right"])), dlt(world, _table(raw["cal_left"]))
    reprojection = []
    for P, side in ((P1, "cal_right"), (P2, "cal_left")):
        x = (P @ np.c_[world, np.ones(len(world))].T)
        reprojection.append(float(np.sqrt(np.mean(np.sum((x[:2] / x[2] - _table(raw[side]).T) ** 2, axis=0)))))
    (K1, R1w, t1), (K2, R2w, t2) = decompose(P1), decompose(P2)
    R, T = R2w @ R1w.T, t2 - R2w @ R1w.T @ t1
    left, right = cv2.imread(str(raw["right"])), cv2.imread(str(raw["left"]))
    size = (left.shape[1], left.shape[0])
    cal = StereoCalibration.from_raw(K1, np.zeros(5), K2, np.zeros(5), R, T, size, alpha=RECTIFY_ALPHA)
    rig_path = RIGS / "cvp2-face.json"
    save_rig(rig_path, cal.rectified_rig(), cal)
    # the facial points, triangulated, in the left camera, then in the rectified left camera
    fl, fr = _table(raw["face_right"]), _table(raw["face_left"])
    X = cv2.triangulatePoints(P1, P2, fl.T.astype(np.float64), fr.T.astype(np.float64))
    X = (X[:3] / X[3]).T
    in_left = (R1w @ X.T).T + t1
    in_rectified = (cal.R1 @ in_left.T).T
    labelled = matrix_to_pose(head_rotation(in_rectified))
    # and in each raw camera: the views differ by the angle between the cameras
    in_second = (R2w @ X.T).T + t2
    per_camera = [matrix_to_pose(head_rotation(points)).as_array().tolist() for points in (in_left, in_second)]
    eyes = float(np.linalg.norm(in_left[list(LEFT_EYE)].mean(0) - in_left[list(RIGHT_EYE)].mean(0)))
    # the estimator on the rectified pair at a working size
    rl, rr = cal.rectify(cv2.cvtColor(left, cv2.COLOR_BGR2RGB), cv2.cvtColor(right, cv2.COLOR_BGR2RGB))
    small, resize = resize_rig(cal.rectified_rig(), width=args.width)
    sl, sr = resize.apply(rl), resize.apply(rr)
    (folder / "left").mkdir(parents=True, exist_ok=True)
    (folder / "right").mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "left" / "000.png"), cv2.cvtColor(sl, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "right" / "000.png"), cv2.cvtColor(sr, cv2.COLOR_RGB2BGR))
    save_rig(folder / "rig.json", small)
    est = Estimator.load(args.model, small, filter=False, distance=BAND, report=lambda message: None)
    try:
        r, why = est.process(sl, sr), None
    except ValueError as exc:  # a baseline this wide needs a search range wider than the image
        r, why = None, str(exc)
    centre = in_rectified.mean(0)
    out = {"snapshot": _head(kind, where), "dlt_reprojection_px": reprojection, "baseline_m": float(np.linalg.norm(T)),
           "eyes_m": eyes, "face_distance_m": float(np.linalg.norm(centre)),
           "labelled": labelled.as_array().tolist(), "labelled_raw_cameras": per_camera,
           "found": bool(r is not None and r.found),
           "box": None if r is None or r.box is None else [int(v) for v in r.box],
           "depth_m": None if r is None else r.depth, "estimated": None if r is None else r.raw.tolist(),
           "not_estimated": why, "rig": str(rig_path.relative_to(HERE.parents[1]))}
    print(f"DLT reprojection {reprojection[0]:.2f} / {reprojection[1]:.2f} px; baseline {out['baseline_m']:.3f} m; "
          f"eyes {100 * eyes:.1f} cm apart; face {out['face_distance_m']:.2f} m away")
    print(f"labelled pan / tilt / roll {labelled.pan:+.1f} / {labelled.tilt:+.1f} / {labelled.roll:+.1f} deg in the "
          f"rectified left camera; in the raw cameras (left, right) "
          + ", ".join("{:+.1f} / {:+.1f} / {:+.1f}".format(*angles) for angles in per_camera))
    if r is None:
        print(f"estimated: not measurable ({why})")
    elif r.found:
        print(f"estimated pan / tilt / roll {r.raw[0]:+.1f} / {r.raw[1]:+.1f} / {r.raw[2]:+.1f} deg "
              f"(head box {out['box']}, {r.depth:.2f} m, {args.width} px wide)")
    else:
        print("estimated: no head found")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
