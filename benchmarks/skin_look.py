r"""The look of skin: rendered faces against the real recordings' faces, by numbers and as a sheet.

Usage::

    python benchmarks/skin_look.py --renders DIR [DIR ...] [--real REAL] [--only NAME,...] \
        [--sheet OUT.png] [--tiles N] [--limit N] [--no-real]

``DIR`` is a dataset of ``stereohead render`` (full frames: its per-pixel classes and head
boxes are used); ``REAL`` the folder of rectified real recordings that
``benchmarks/real/prepare.py`` wrote (``REAL/NAME/left``), read with the hand-drawn head boxes
of ``benchmarks/real/boxes/NAME.json``. Both sides are measured on the same skin, from the eyes
down to above the mouth, between the outer eye corners (cheeks and nose): on real faces the
middle half of the drawn box's width and 40-70 % of its height (the box runs from the hair to
the chin, ears included), from frames whose box lies inside the image content and whose region
does not hold the calibration board (:func:`board_share`); on renders the same part found from
the face's landmarks (:func:`landmark_region`), its head-class pixels only (a hand in front, the
background, are left out), of faces turned less than :data:`MAX_PAN`. Each region is resized
to a fixed width first, so that the texture figures compare faces seen at different distances.

Figures per face, averaged per group (a render folder's lighting preset, a real recording):

* **L\*, a\*, b\*, C\*, hue** -- CIELAB of the sRGB pixels (D65): the mean lightness, the
  red-green and yellow-blue axes, the chroma ``hypot(a*, b*)`` of the mean colour and its hue
  angle in degrees. Gray skin has a low C\*; warm skin a hue of about 40-70 degrees.
* **speckle** -- the robust spread (1.4826 x median absolute deviation) of the gray image's
  high-pass relative to its local mean, ``(g - G(g)) / G(g)`` with a Gaussian ``G`` of
  :data:`HIGHPASS_SIGMA` px at the fixed width: mottling, grain and render noise.
* **edges** -- the share of face pixels whose log-gray gradient (after a
  :data:`EDGE_SIGMA` px blur) exceeds :data:`EDGE_STEP` per pixel: hard shading terminators
  and highlights.

``--sheet`` writes the faces as a PNG (a row of each render folder's crops, then a row of each
recording's) for a person to compare; it must lie outside the project when real faces are on
it (the recordings carry no licence: none of their pixels may enter the project).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereohead.data.renders import CLASS_HEAD, open_dataset
from stereohead.live.sources import read_image

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(HERE / "real"))
from bench import inside_content, load_boxes  # noqa: E402

#: The measured part of a real head box (hair to chin, ears included), as shares of its width and height:
#: from the eyes to above the mouth, between the outer eye corners.
REGION_X = (0.25, 0.75)
REGION_Y = (0.40, 0.70)
#: The same part of a rendered face from its landmarks: between the outer eye corners, from the eye line
#: this share of the way down to the mouth line.
EYES_TO_MOUTH = 0.7
#: Width (px) every face region is resized to before the texture figures.
REGION_WIDTH = 64
#: Rendered faces turned further than this (pan, degrees) are left out: the real subjects face the camera.
MAX_PAN = 45.0
#: Smallest face region (px wide, before resizing) that is measured.
MIN_REGION_WIDTH = 12
#: Smallest share of the region that must be skin (head class, image content) to be measured.
MIN_COVER = 0.6
#: Gaussian of the high-pass (px at REGION_WIDTH).
HIGHPASS_SIGMA = 1.0
#: Blur before the gradient (px at REGION_WIDTH) and the per-pixel log step that counts as an edge.
EDGE_SIGMA = 1.0
EDGE_STEP = 0.08
#: A real face with more than this share of bright pixels (CIELAB L* > 50) of no skin colour (C* < 6, or a hue
#: outside SKIN_HUE: the bluish white of a screen) in its region has the calibration board (a phone or tablet
#: showing a checkerboard) in front of it, and is left out.
MAX_BOARD_SHARE = 0.01
SKIN_HUE = (-45.0, 95.0)
#: Default folder of the rectified real recordings.
DEFAULT_REAL = Path("/work/real/bench")
FIGURES = ("L*", "a*", "b*", "C*", "hue", "speckle", "edges")


@dataclass
class FaceCrop:
    """One face to measure.

    Attributes
    ----------
    group : str
        What it is averaged with: ``'FOLDER/preset'`` for renders, the recording's name for real faces.
    head : (H, W, 3) uint8
        RGB crop of the whole head box (for the sheet).
    region : (h, w, 3) uint8
        RGB crop of the measured region.
    valid : (h, w) bool
        The region's skin pixels (head class, or image content).
    """

    group: str
    head: np.ndarray
    region: np.ndarray
    valid: np.ndarray


def region_of(box) -> tuple[float, float, float, float]:
    """The measured region (x0, y0, x1, y1) of a real head box ``box`` (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    w, h = x1 - x0, y1 - y0
    return x0 + REGION_X[0] * w, y0 + REGION_Y[0] * h, x0 + REGION_X[1] * w, y0 + REGION_Y[1] * h


def landmark_region(landmarks: dict[str, np.ndarray]) -> tuple[float, float, float, float]:
    """The measured region (x0, y0, x1, y1) of a rendered face from its 2D landmarks (name -> (x, y) pixels).

    The same skin as :func:`region_of` takes from a drawn box, found from the face itself, so that
    hair falling over the forehead or a head turned in its box does not move it off the cheeks.
    """
    eyes = np.array([landmarks["left_eye_outer"], landmarks["right_eye_outer"]])
    eye_y = 0.5 * (landmarks["left_eye_centre"][1] + landmarks["right_eye_centre"][1])
    mouth_y = 0.5 * (landmarks["mouth_left"][1] + landmarks["mouth_right"][1])
    return (float(eyes[:, 0].min()), float(eye_y), float(eyes[:, 0].max()),
            float(eye_y + EYES_TO_MOUTH * (mouth_y - eye_y)))


def _slices(region, shape: tuple[int, ...]) -> tuple[slice, slice] | None:
    # Rows and columns of a region, None when it is too small or leaves the image.
    rx0, ry0, rx1, ry1 = (int(round(v)) for v in region)
    if rx1 - rx0 < MIN_REGION_WIDTH or ry1 - ry0 < MIN_REGION_WIDTH // 2:
        return None
    if rx0 < 0 or ry0 < 0 or rx1 > shape[1] or ry1 > shape[0]:
        return None
    return slice(ry0, ry1), slice(rx0, rx1)


def _crop(group: str, image: np.ndarray, valid: np.ndarray, box, region) -> FaceCrop | None:
    rows_cols = _slices(region, image.shape)
    if rows_cols is None:
        return None
    rows, cols = rows_cols
    region_valid = valid[rows, cols]
    if region_valid.mean() < MIN_COVER:
        return None
    x0, y0, x1, y1 = (int(v) for v in box)
    head = image[max(y0, 0):y1, max(x0, 0):x1]
    return FaceCrop(group=group, head=head, region=image[rows, cols], valid=region_valid)


def render_crops(folder: Path, limit: int | None = None) -> list[FaceCrop]:
    """The faces of a rendered dataset (its first ``limit`` samples), grouped by ``'FOLDER/lighting preset'``."""
    ds = open_dataset(folder)
    ds.require_full_frames("skin_look")
    crops = []
    for i in range(len(ds) if limit is None else min(limit, len(ds))):
        s = ds[i]
        if s.head_box[0] < 0:
            continue
        if abs(float(s.pose[0])) > MAX_PAN:  # a cheek turned away is not the region drawn on real faces
            continue
        head = cv2.erode((s.classes == CLASS_HEAD).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        marks = {name: s.landmarks_2d[i] for i, name in enumerate(s.landmark_names)}
        crop = _crop(f"{folder.name}/{s.lighting}", s.left, head, s.head_box, landmark_region(marks))
        if crop is not None:
            crops.append(crop)
    return crops


def real_crops(name: str, real: Path) -> list[FaceCrop]:
    """The faces of real recording ``name`` (its rectified left images), from its hand-drawn head boxes."""
    crops = []
    for stem, entry in sorted(load_boxes(name).items()):
        path = real / name / "left" / f"{stem}.png"
        if entry.get("head") is None or not path.is_file():
            continue
        image = read_image(path)
        if not inside_content(entry["head"], image):  # cut by the border, or stretched by rectification there
            continue
        crop = _crop(name, image, image.max(axis=2) > 0, entry["head"], region_of(entry["head"]))
        if crop is not None and board_share(crop) <= MAX_BOARD_SHARE:
            crops.append(crop)
    return crops


def board_share(crop: FaceCrop) -> float:
    """Share of the region's pixels that are bright and of no skin colour: the calibration board's white squares."""
    lab = cv2.cvtColor(crop.region.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)
    chroma = np.hypot(lab[..., 1], lab[..., 2])
    hue = np.degrees(np.arctan2(lab[..., 2], lab[..., 1]))
    not_skin = (chroma < 6.0) | (hue < SKIN_HUE[0]) | (hue > SKIN_HUE[1])
    return float(((lab[..., 0] > 50.0) & not_skin)[crop.valid].mean())


def _masked_blur(gray: np.ndarray, valid: np.ndarray, sigma: float) -> np.ndarray:
    # Normalised convolution: the blur of the skin alone, so the background does not leak in at the border.
    w = valid.astype(np.float32)
    num = cv2.GaussianBlur(gray * w, (0, 0), sigma)
    den = cv2.GaussianBlur(w, (0, 0), sigma)
    # Pixels far from any skin (where den vanishes) keep their own value; the figures never read them.
    return np.where(den > 1e-3, num / np.maximum(den, 1e-3), gray)


def measure(crop: FaceCrop) -> dict[str, float]:
    """The figures of one face (see the module docstring)."""
    px = crop.region[crop.valid].reshape(-1, 1, 3)
    lab = cv2.cvtColor(px.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab).reshape(-1, 3)
    lightness, a, b = (float(v) for v in lab.mean(axis=0))
    h, w = crop.valid.shape
    size = (REGION_WIDTH, max(int(round(REGION_WIDTH * h / w)), 8))
    rgb = cv2.resize(crop.region, size, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    valid = cv2.resize(crop.valid.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.99
    gray = rgb @ np.array([0.299, 0.587, 0.114], np.float32) + 1.0 / 255.0
    # The figures are read inside the skin, away from its border, where both blurs see skin alone.
    inner = cv2.erode(valid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    if inner.sum() < 16:
        inner = valid
    local = _masked_blur(gray, valid, HIGHPASS_SIGMA)
    high = (gray / local - 1.0)[inner]
    speckle = 1.4826 * float(np.median(np.abs(high - np.median(high))))
    log_gray = np.log(_masked_blur(gray, valid, EDGE_SIGMA))
    gx = cv2.Sobel(log_gray, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(log_gray, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    edges = float((np.hypot(gx, gy)[inner] > EDGE_STEP).mean())
    return {"L*": lightness, "a*": a, "b*": b, "C*": math.hypot(a, b), "hue": math.degrees(math.atan2(b, a)),
            "speckle": speckle, "edges": edges}


def summarise(crops: list[FaceCrop]) -> dict[str, dict[str, float]]:
    """Mean figures per group, in the order the groups first appear, with the face count ``n``."""
    by_group: dict[str, list[dict[str, float]]] = {}
    for crop in crops:
        by_group.setdefault(crop.group, []).append(measure(crop))
    return {g: {"n": len(rows), **{k: float(np.mean([r[k] for r in rows])) for k in FIGURES}}
            for g, rows in by_group.items()}


def pooled(rows: list[dict[str, float]]) -> dict[str, float]:
    """The unweighted mean of group rows (each preset or recording counts once)."""
    return {"n": sum(r["n"] for r in rows), **{k: float(np.mean([r[k] for r in rows])) for k in FIGURES}}


def table(summary: dict[str, dict[str, float]]) -> str:
    """The figures as a Markdown table."""
    lines = ["| faces | n | " + " | ".join(FIGURES) + " |", "|---|---:|" + "---:|" * len(FIGURES)]
    for group, row in summary.items():
        cells = [f"{row[k]:.1f}" if k in ("L*", "a*", "b*", "C*", "hue") else f"{row[k]:.3f}" for k in FIGURES]
        lines.append(f"| {group} | {row['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _tile(crop: FaceCrop, width: int = 120, height: int = 150) -> np.ndarray:
    head = cv2.resize(crop.head, (width, height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(head, cv2.COLOR_RGB2BGR)


def sheet(rows: dict[str, list[FaceCrop]], out: Path, tiles: int) -> None:
    """A PNG of up to ``tiles`` head crops per row, each row labelled with its name."""
    label_w, tile_w, tile_h, pad = 220, 120, 150, 4
    canvas = np.full((len(rows) * (tile_h + pad) + pad, label_w + tiles * (tile_w + pad) + pad, 3), 255, np.uint8)
    for r, (name, crops) in enumerate(rows.items()):
        y = pad + r * (tile_h + pad)
        cv2.putText(canvas, name, (6, y + tile_h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        for c, crop in enumerate(crops[:tiles]):
            x = label_w + pad + c * (tile_w + pad)
            canvas[y:y + tile_h, x:x + tile_w] = _tile(crop, tile_w, tile_h)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), canvas)


def _spread(crops: list[FaceCrop], k: int) -> list[FaceCrop]:
    # Every other face of a long list, so a row shows several people rather than the first few frames.
    step = max(len(crops) // max(k, 1), 1)
    return crops[::step][:k]


def main(argv: list[str] | None = None) -> int:
    """Print the table of render groups and real recordings; write the sheet when asked."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--renders", type=Path, nargs="*", default=[], help="stereohead render dataset folders")
    ap.add_argument("--real", type=Path, default=DEFAULT_REAL, help=f"rectified recordings (default {DEFAULT_REAL})")
    ap.add_argument("--only", default=None, help="comma-separated recordings (default: every one with boxes)")
    ap.add_argument("--no-real", action="store_true", help="renders only")
    ap.add_argument("--sheet", type=Path, default=None, help="PNG of the faces (outside the project with real faces)")
    ap.add_argument("--tiles", type=int, default=8, help="faces per row of the sheet")
    ap.add_argument("--limit", type=int, default=None, help="the first LIMIT samples of each render folder")
    args = ap.parse_args(argv)

    rows: dict[str, list[FaceCrop]] = {}
    render_groups: list[str] = []
    for folder in args.renders:
        crops = render_crops(folder, args.limit)
        rows[folder.name] = _spread(crops, args.tiles)
        summary = summarise(crops)
        render_groups += list(summary)
        summary[f"{folder.name} (all presets)"] = pooled(list(summary.values()))
        print(table(summary), end="\n\n")
    if not args.no_real:
        names = args.only.split(",") if args.only else sorted(p.stem for p in (HERE / "real" / "boxes").glob("*.json"))
        real_summary = {}
        for name in names:
            crops = real_crops(name, args.real)
            if crops:
                rows[name] = _spread(crops, args.tiles)
                real_summary.update(summarise(crops))
        if real_summary:
            real_summary["real (all recordings)"] = pooled(list(real_summary.values()))
            print(table(real_summary))
    if args.sheet is not None:
        out = args.sheet.resolve()
        if not args.no_real and out.is_relative_to(PROJECT):
            raise SystemExit(f"skin_look: {out} lies in the project; real faces may not enter it (use --no-real)")
        sheet(rows, out, args.tiles)
        print(f"\nsheet: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
