r"""Check each recording's calibrated scale against the faces in it: a wrong square size shows here.

Usage::

    python benchmarks/real/face_scale.py REAL [--only NAME,...] [--min-score 0.8]

A board's square size sets the scale of a stereo calibration: the baseline, and with it every depth,
grows with it. Where a recording's square size is assumed, its faces tell whether the assumption
holds. For each BlazeFace face in a recording's rectified left images, the central half of the face
is found again in the right image on the same rows (normalised correlation, ``cv2.matchTemplate``,
only disparities a point in front of the camera can have); where the match scores at least
``--min-score``, its disparity ``d`` gives the face's width, ``w * B / d`` (``w`` the face box's
width in pixels, ``B`` the rig's baseline), which needs no depth at all. Printed per recording: the
faces matched, the median width and its ratio to BlazeFace's face model
(:data:`~stereohead.frontend.detect.face.BLAZEFACE_FACE_MODEL`): a ratio far from 1 (beyond about
0.7-1.4, the spread of real faces) says the baseline, and so the square size, is off by about that
factor.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from bench import left_images  # benchmarks/real/bench.py, beside this script

from stereohead import load_rig
from stereohead.frontend.detect.blazeface import BlazeFace
from stereohead.frontend.detect.face import BLAZEFACE_FACE_MODEL
from stereohead.live.sources import read_image


def _gray(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


def face_disparity(left: np.ndarray, right: np.ndarray, face) -> tuple[float, float]:
    """``(disparity px, score)`` of the central half of ``face`` (x0, y0, x1, y1) found in ``right`` on its rows.

    ``left`` and ``right`` are the rectified pair's gray images.
    """
    x0, y0, x1, y1 = (int(round(float(v))) for v in face)
    qx, qy = (x1 - x0) // 4, (y1 - y0) // 4
    px0, py0, px1, py1 = x0 + qx, y0 + qy, x1 - qx, y1 - qy
    if px1 - px0 < 8 or py1 - py0 < 8 or px0 < 0 or py0 < 0 or py1 > left.shape[0]:
        return float("nan"), float("nan")
    patch = left[py0:py1, px0:px1]
    # The same rows (a rectified pair), and only columns left of the face's own: a point in front
    # of the camera lies farther left in the right image.
    strip = right[py0:py1, : px1]
    if strip.shape[1] < patch.shape[1]:
        return float("nan"), float("nan")
    scores = cv2.matchTemplate(strip, patch, cv2.TM_CCOEFF_NORMED)[0]
    best = int(np.argmax(scores))
    return float(px0 - best), float(scores[best])


def recording_scale(folder: Path, min_score: float, finder: BlazeFace) -> dict:
    """Faces of one prepared recording matched in its right images, and the face width they give."""
    rig = load_rig(folder / "rig.json")
    widths = []
    for left_path in left_images(folder):
        left, right = read_image(left_path), read_image(folder / "right" / left_path.name)
        left_gray, right_gray = _gray(left), _gray(right)  # once a pair, for all its faces
        for face in finder(left):
            disparity, score = face_disparity(left_gray, right_gray, face.box)
            if score >= min_score and disparity > 0:
                widths.append(float(face.box[2] - face.box[0]) * rig.baseline / disparity)
    width = float(np.median(widths)) if widths else float("nan")
    return {"recording": folder.name, "baseline": rig.baseline, "faces": len(widths), "face_width": width,
            "ratio": width / BLAZEFACE_FACE_MODEL.width_mean}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("real", type=Path, help="folder of prepared recordings (prepare.py --out)")
    p.add_argument("--only", help="comma-separated recording names (default: every one in REAL)")
    p.add_argument("--min-score", type=float, default=0.8, help="normalised correlation a face's match needs")
    p.add_argument("--json", type=Path, help="write the rows")
    a = p.parse_args(argv)
    if not (0.0 < a.min_score <= 1.0):
        sys.exit(f"face_scale: --min-score must lie in (0, 1], not {a.min_score}")
    if not a.real.is_dir():
        sys.exit(f"face_scale: {a.real} is not a folder of prepared recordings")
    names = a.only.split(",") if a.only else sorted(d.name for d in a.real.iterdir() if (d / "rig.json").is_file())
    finder, rows = BlazeFace(), []
    print("| recording | baseline mm | faces matched | median face width m | ratio to the face model |")
    print("|---|---|---|---|---|")
    for name in names:
        folder = a.real / name
        if not (folder / "rig.json").is_file():
            sys.exit(f"face_scale: {folder} has no rig.json")
        row = recording_scale(folder, a.min_score, finder)
        rows.append(row)
        cells = (name, f"{1e3 * row['baseline']:.1f}", row["faces"], f"{row['face_width']:.3f}", f"{row['ratio']:.2f}")
        print("| " + " | ".join(map(str, cells)) + " |", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
