r"""The head box a BlazeFace face implies, fitted on hand-drawn real heads (``HEAD_FROM_BLAZEFACE``).

Usage::

    python benchmarks/real/face_head.py REAL [--only NAME,...]

For each whole head drawn in ``boxes/NAME.json`` of the recordings named (default: the first four
of ``recordings.toml``, on which the shipped constant was fitted; the later ones take no part), the
BlazeFace face whose centre lies inside the drawn box gives one row: the head's width and height in
face-box widths, its centre's offset from the face box's (down, sideways) in face-box widths and the
nose tip's sideways offset. Prints each row and the fit in
:data:`stereohead.frontend.detect.face.HEAD_FROM_BLAZEFACE`'s form: width, height and down as
medians, sideways ``a * nose + b`` by least squares.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench import load_boxes  # benchmarks/real/bench.py, beside this script

from stereohead.frontend.detect.blazeface import BlazeFace
from stereohead.live.sources import read_image

FIT_ON = ("jegovila-tablet", "jegovila-lab", "badstarss-tablet", "skyra-room")


def face_rows(real: Path, names) -> list[tuple]:
    """``(recording, frame, width, height, down, sideways, nose)`` of each drawn whole head with a face."""
    finder, rows = BlazeFace(), []
    for name in names:
        for stem, entry in load_boxes(name).items():
            if not (entry.get("whole") and entry.get("head")):
                continue
            hx0, hy0, hx1, hy1 = entry["head"]
            for face in finder(read_image(str(real / name / "left" / f"{stem}.png"))):
                x0, y0, x1, y1 = (float(v) for v in face.box)
                cx, cy, w = 0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0
                if hx0 <= cx < hx1 and hy0 <= cy < hy1:
                    rows.append((name, stem, (hx1 - hx0) / w, (hy1 - hy0) / w, (0.5 * (hy0 + hy1) - cy) / w,
                                 (0.5 * (hx0 + hx1) - cx) / w, (float(face.keypoints[2][0]) - cx) / w))
                    break
    return rows


def fit(rows: list[tuple]) -> tuple[float, float, float, float, float]:
    """``(width, height, down, a, b)`` of the rows."""
    a = np.array([r[2:] for r in rows], dtype=np.float64)
    (slope, offset), *_ = np.linalg.lstsq(np.c_[a[:, 4], np.ones(len(a))], a[:, 3], rcond=None)
    return float(np.median(a[:, 0])), float(np.median(a[:, 1])), float(np.median(a[:, 2])), float(slope), float(offset)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("real", type=Path, help="folder of prepared recordings (prepare.py --out)")
    p.add_argument("--only", help="comma-separated recording names (default: the four the constant was fitted on)")
    args = p.parse_args(argv)
    names = args.only.split(",") if args.only else FIT_ON
    missing = [n for n in names if not (args.real / n / "left").is_dir()]
    if missing:
        raise SystemExit(f"face_head: {args.real} holds no prepared {', '.join(missing)} (run prepare.py)")
    rows = face_rows(args.real, names)
    if len(rows) < 3:
        raise SystemExit(f"face_head: {len(rows)} whole heads with a face: too few to fit")
    for r in rows:
        print(r[0], r[1], " ".join(f"{v:+.3f}" for v in r[2:]))
    print(f"{len(rows)} heads: HEAD_FROM_BLAZEFACE = ({', '.join(f'{v:.3f}' for v in fit(rows))})")


if __name__ == "__main__":
    main()
