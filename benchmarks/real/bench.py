r"""The real-data bench: the full estimator on real rectified stereo pairs, scored against hand-drawn head boxes.

Usage::

    python benchmarks/real/bench.py REAL [--only NAME,...] [--boxes DIR] [--model M] [--detector D] \
        [--json FILE] [--sheets DIR] [--depth-sheets DIR]

``REAL`` is the folder ``prepare.py`` wrote (``REAL/NAME/left``, ``right``, ``rig.json``), or
any folder laid out the same way, with a ``NAME.json`` of boxes for each recording in ``--boxes``
(default: ``boxes/`` beside this script). Recordings the team has not seen are scored the same
way: by default every recording of ``REAL`` that has boxes is scored. Each recording runs through
:class:`stereohead.Estimator` as a user runs it: its own disparity, detection and crops, no
Kalman filter (the pairs are not a video), the camera-to-head band of ``recordings.toml``, else
the boxes file's ``"distance": "LO:HI"``, else none (the estimator's default, as a user who gives
no ``--distance`` runs it; ``--no-band`` runs every recording so).

Scored per frame against the hand-drawn boxes (``boxes/NAME.json``, on the rectified left
image; the subject is the nearest person):

* the subject's head wholly in view (drawn so, and its box, widened by 4 px, inside the image's
  content: :func:`inside_content`): **found** (a box with IoU >= 0.5), **false** (a box elsewhere)
  or **missed** (no box);
* the head partly in view (cut by the border or hidden by the board): a box on it (IoU >= 0.5
  or most of the box's image content inside it) is neither found nor false; a box elsewhere is false;
* no head in view: any box is false.

Every false box is told by what it covers: a farther person's head, the head's surroundings, or
the room; and whether it lies outside the band given (never allowed; the detector's own test,
:func:`stereohead.frontend.detect.base.in_band`). Pan and tilt are
scored where a recording's boxes carry labels.

Printed: a table per recording and over all (found / whole heads, false / frames, missed),
the mean detection time; ``--json`` writes it all, frame by frame; ``--sheets DIR`` writes a
contact sheet of each recording (its images, with the drawn box in green, the estimator's in
red or blue with its angles) outside the project; ``--depth-sheets DIR`` the same drawn on the
estimator's depth map instead of the images (``docs/real-NAME.png``: no pixel of the
recordings, which carry no licence, enters the project).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from stereohead import Estimator, load_rig
from stereohead.distance import check_distance
from stereohead.errors import UserError
from stereohead.frontend.detect.base import box_iou, head_distance, in_band
from stereohead.live.sources import read_image

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from prepare import load_recordings  # noqa: E402

IOU_HIT = 0.5


#: Image files a recording's ``left`` / ``right`` folders may hold (a left and a right image share a name).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def boxes_file(name: str, folder: Path = HERE / "boxes") -> dict:
    """Recording ``name``'s whole boxes file: its ``frames`` (frame stem -> entry) and optional ``distance``."""
    path = folder / f"{name}.json"
    if not path.is_file():
        raise SystemExit(f"bench: no hand-drawn boxes {path} for recording {name}")
    return json.loads(path.read_text())


def load_boxes(name: str, folder: Path = HERE / "boxes") -> dict:
    """The hand-drawn boxes of recording ``name``: frame stem -> its entry."""
    return boxes_file(name, folder)["frames"]


def recording_band(name: str, recordings: dict, boxes: dict) -> tuple[float, float] | None:
    """The camera-to-head band (m) a recording is run with: ``recordings.toml``'s, its ``boxes`` file's, or None."""
    text = recordings.get(name, {}).get("distance") or boxes.get("distance")
    if text is None:
        return None
    try:
        return check_distance(str(text))
    except UserError as exc:
        raise SystemExit(f"bench: {name}: {exc}") from None


def recording_names(real: Path, recordings: dict, folder: Path = HERE / "boxes") -> list[str]:
    """The recordings of ``real`` with a rig and boxes: those of ``recordings.toml`` in its order, then the rest."""
    present = sorted(p.name for p in real.iterdir()
                     if (p / "rig.json").is_file() and (folder / f"{p.name}.json").is_file())
    return [n for n in recordings if n in present] + [n for n in present if n not in recordings]


def left_images(folder: Path) -> list[Path]:
    """The left images of a recording, by name."""
    return sorted(p for p in (folder / "left").iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _inside_share(box, region, content: np.ndarray | None = None) -> float:
    """Share of ``box``'s area that lies inside ``region``.

    With ``content`` (a bool image: the pixels with image content), of the box's content pixels
    only: a box on a head cut by the border may reach into the black margins beyond it.
    """
    if content is not None:
        x0, y0, x1, y1 = (max(int(v), 0) for v in box)
        inside = content[y0:y1, x0:x1]
        rx0, ry0, rx1, ry1 = (int(v) for v in region)
        within = np.zeros_like(inside)
        within[max(ry0 - y0, 0):max(ry1 - y0, 0), max(rx0 - x0, 0):max(rx1 - x0, 0)] = True
        return float((inside & within).sum() / max(inside.sum(), 1))
    bx0, by0, bx1, by1 = (float(v) for v in box)
    rx0, ry0, rx1, ry1 = (float(v) for v in region)
    iw, ih = max(0.0, min(bx1, rx1) - max(bx0, rx0)), max(0.0, min(by1, ry1) - max(by0, ry0))
    return iw * ih / max((bx1 - bx0) * (by1 - by0), 1.0)


def inside_content(box, left: np.ndarray, margin: int = 4) -> bool:
    """Whether ``box`` widened by ``margin`` px lies in the image's content (not its black rectification margins).

    Tested along the middle of the widened box's four edges (a head is round: its box's corners may
    fall outside a curved content border while the head does not). A head whose box reaches the
    content's edge may be cut by it: it is not wholly in view, whatever the drawn entry says.
    """
    gray = left if left.ndim == 2 else left.max(axis=2)
    height, width = gray.shape
    x0, y0, x1, y1 = (int(v) for v in box)
    x0, y0, x1, y1 = x0 - margin, y0 - margin, x1 - 1 + margin, y1 - 1 + margin
    for xa, ya, xb, yb in ((x0, y0, x1, y0), (x0, y1, x1, y1), (x0, y0, x0, y1), (x1, y0, x1, y1)):
        xs = np.linspace(xa, xb, 30)[6:-6].round().astype(int)
        ys = np.linspace(ya, yb, 30)[6:-6].round().astype(int)
        if ((xs < 0) | (xs >= width) | (ys < 0) | (ys >= height)).any() or not (gray[ys, xs] > 0).all():
            return False
    return True


def score_frame(entry: dict, box, depth: float, band: tuple[float, float], rig,
                content: np.ndarray | None = None) -> dict:
    """One frame's outcome against its hand-drawn entry.

    ``entry``: ``{"head": [x0, y0, x1, y1] or null, "whole": bool, "others": [[...], ...]}``.
    Returns ``outcome`` (found, false, missed, partial-hit, none), the IoU with the drawn head, and for a
    false box what it covers (``other-person``, ``near-head``, ``room``) and whether it lies outside the band.
    """
    head, whole = entry.get("head"), bool(entry.get("whole", False))
    out = {"iou": box_iou(box, head) if box is not None and head is not None else 0.0,
           "whole_head": head is not None and whole}
    if box is None:
        out["outcome"] = "missed" if head is not None and whole else "none"
        return out
    on_head = head is not None and (out["iou"] >= IOU_HIT
                                    or (not whole and _inside_share(box, head, content) >= 0.6))
    if on_head:
        out["outcome"] = "found" if whole else "partial-hit"
        return out
    out["outcome"] = "false"
    if any(box_iou(box, o) >= 0.3 or _inside_share(box, o) >= 0.6 for o in entry.get("others", [])):
        out["covers"] = "other-person"
    elif head is not None and box_iou(box, head) > 0.0:
        out["covers"] = "near-head"
    else:
        out["covers"] = "room"
    out["outside_band"] = bool(math.isfinite(depth) and not in_band(head_distance(depth, box, rig), band))
    return out


def run_recording(name: str, folder: Path, band: tuple[float, float] | None, model, detector: str,
                  boxes: dict, depth_maps: dict | None = None) -> dict:
    """The estimator over one recording's rectified pairs, each frame scored against ``boxes`` (:func:`load_boxes`).

    ``band`` None runs the estimator without one (its default). ``depth_maps``, if given, receives
    each frame's depth map (m, NaN: none), by frame stem.
    """
    rig = load_rig(folder / "rig.json")
    est = Estimator.load(model, rig, filter=False, distance=band, detector=detector, report=lambda message: None)
    frames = []
    for left_path in left_images(folder):
        stem = left_path.stem
        if stem not in boxes:
            raise SystemExit(f"bench: {name}: frame {stem} has no hand-drawn entry in {name}.json")
        left, right = read_image(left_path), read_image(folder / "right" / left_path.name)
        entry = dict(boxes[stem])
        entry["whole"] = (bool(entry.get("whole")) and entry.get("head") is not None
                          and inside_content(entry["head"], left))
        t0 = time.perf_counter()
        r = est.process(left, right)
        ms = 1e3 * (time.perf_counter() - t0)
        if depth_maps is not None:
            depth_maps[stem] = r.frontend.depth
        box = None if r.box is None else [int(v) for v in r.box]
        row = {"frame": stem, "file": left_path.name, "box": box, "depth": r.depth, "pan": r.raw[0],
               "tilt": r.raw[1], "ms": ms,
               "detection_ms": r.timings.get("detection", math.nan),
               **score_frame(entry, box, r.depth, band, rig, left.max(axis=2) > 0)}
        frames.append(row)
    return {"recording": name, "band": None if band is None else list(band), "frames": frames, **summarise(frames)}


def summarise(frames: list[dict]) -> dict:
    """Counts and rates of a list of scored frames."""
    count = {k: sum(f["outcome"] == k for f in frames) for k in ("found", "false", "missed", "partial-hit", "none")}
    whole = sum(f["whole_head"] for f in frames)
    return {"n": len(frames), "whole_heads": whole, **count,
            "found_rate": count["found"] / whole if whole else math.nan,
            "false_rate": count["false"] / len(frames) if frames else math.nan,
            "outside_band": sum(bool(f.get("outside_band")) for f in frames),
            "false_covers": {c: sum(f.get("covers") == c for f in frames)
                             for c in ("other-person", "near-head", "room")},
            "detection_ms": float(np.mean([f["detection_ms"] for f in frames])) if frames else math.nan}


#: Depth-map sheets show the depth in steps of this many of the colour map's 256 levels.
DEPTH_LEVEL_STEP = 8


def sheet(name: str, folder: Path, result: dict, out: Path, boxes: dict, depth_maps: dict | None = None,
          tile_width: int = 320) -> Path:
    """A contact sheet of one recording: drawn box green, the estimator's red (false) or blue (found).

    Drawn on the left images, or with ``depth_maps`` (frame stem -> depth, m) on the estimator's
    depth maps instead (near yellow, far blue, black: no depth).
    """
    tiles = []
    for f in result["frames"]:
        if depth_maps is not None:
            d = depth_maps[f["frame"]]
            valid = np.isfinite(d)
            scaled = np.zeros(d.shape, np.uint8)
            if valid.any():
                lo, hi = np.percentile(d[valid], [2, 98])
                scaled[valid] = np.clip(255 - 215 * (d[valid] - lo) / max(hi - lo, 1e-6), 0, 255).astype(np.uint8)
            # a few dozen levels show where the depth lies and keep the sheet small (a real matcher's
            # noise in all 256 levels does not compress)
            scaled = (scaled // DEPTH_LEVEL_STEP) * DEPTH_LEVEL_STEP
            image = cv2.applyColorMap(scaled, cv2.COLORMAP_VIRIDIS)
            image[~valid] = 0
        else:
            image = cv2.imread(str(folder / "left" / f.get("file", f"{f['frame']}.png")))
        entry = boxes[f["frame"]]
        if entry.get("head") is not None:
            x0, y0, x1, y1 = entry["head"]
            cv2.rectangle(image, (x0, y0), (x1, y1), (0, 220, 0), 2 if entry.get("whole") else 1)
        for o in entry.get("others", []):
            cv2.rectangle(image, tuple(o[:2]), tuple(o[2:]), (0, 160, 0), 1)
        if f["box"] is not None:
            colour = (0, 0, 255) if f["outcome"] == "false" else (255, 120, 0)
            x0, y0, x1, y1 = f["box"]
            cv2.rectangle(image, (x0, y0), (x1, y1), colour, 2)
        scale = tile_width / image.shape[1]
        # a depth tile keeps its few colours (nearest pixels): the sheet is stored as a palette image
        tile = cv2.resize(image, (tile_width, round(image.shape[0] * scale)),
                          interpolation=cv2.INTER_AREA if depth_maps is None else cv2.INTER_NEAREST)
        text = f"{f['frame']} {f['outcome']}"
        if f["box"] is not None:
            text += f" {f['depth']:.2f}m pan {f['pan']:+.0f} tilt {f['tilt']:+.0f}"
        cv2.putText(tile, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                    cv2.LINE_AA if depth_maps is None else cv2.LINE_8)
        tiles.append(tile)
    height = max(t.shape[0] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, height - t.shape[0], 0, 0, cv2.BORDER_CONSTANT) for t in tiles]
    columns = min(1920 // tile_width, len(tiles))
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    grid = np.vstack([np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)])
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"real-{name}.png"
    colours = len(np.unique(grid.reshape(-1, 3), axis=0)) if depth_maps is not None else None
    if colours is not None and colours <= 256:
        from PIL import Image

        Image.fromarray(grid[..., ::-1]).quantize(colors=colours, method=Image.Quantize.FASTOCTREE,
                                                  dither=Image.Dither.NONE).save(path, optimize=True)
    else:
        cv2.imwrite(str(path), grid, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return path


def _table(results: list[dict]) -> str:
    lines = ["| recording | frames | whole heads | found | false | missed | false on: other person / near head / "
             "room | outside band | detection ms |", "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        covers = r["false_covers"]
        lines.append(f"| {r['recording']} | {r['n']} | {r['whole_heads']} | {r['found']} "
                     f"({100 * r['found_rate']:.1f} %) | {r['false']} ({100 * r['false_rate']:.1f} %) | "
                     f"{r['missed']} | "
                     f"{covers['other-person']} / {covers['near-head']} / {covers['room']} | {r['outside_band']} | "
                     f"{r['detection_ms']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("real", type=Path, help="folder of prepared recordings (prepare.py --out)")
    p.add_argument("--only", help="comma-separated recording names (default: every one of REAL with boxes)")
    p.add_argument("--boxes", type=Path, default=HERE / "boxes", help="folder of the recordings' NAME.json boxes")
    p.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    p.add_argument("--detector", default="disparity", help="head detector of the estimator")
    p.add_argument("--no-band", action="store_true",
                   help="run every recording without its band: the estimator's default, as a user who gives "
                        "no --distance runs it")
    p.add_argument("--json", type=Path, help="write every figure, frame by frame")
    p.add_argument("--sheets", type=Path, help="contact sheets with the recordings' images (keep outside the project)")
    p.add_argument("--depth-sheets", type=Path, help="contact sheets drawn on the depth maps (docs/)")
    args = p.parse_args(argv)
    if not args.real.is_dir():
        raise SystemExit(f"bench: {args.real} is not a folder of recordings")
    recordings = load_recordings()
    names = args.only.split(",") if args.only else recording_names(args.real, recordings, args.boxes)
    if not names:
        raise SystemExit(f"bench: no recording of {args.real} has a rig.json and boxes in {args.boxes}")
    for name in names:
        if not (args.real / name / "rig.json").is_file():
            raise SystemExit(f"bench: {args.real / name} is not a prepared recording (no rig.json)")
    results = []
    for name in names:
        drawn = boxes_file(name, args.boxes)  # read once: the band and the frames' boxes
        band = None if args.no_band else recording_band(name, recordings, drawn)
        boxes = drawn["frames"]
        depth_maps = {} if args.depth_sheets is not None else None
        result = run_recording(name, args.real / name, band, args.model, args.detector, boxes, depth_maps)
        results.append(result)
        if args.sheets is not None:
            sheet(name, args.real / name, result, args.sheets, boxes)
        if args.depth_sheets is not None:
            sheet(name, args.real / name, result, args.depth_sheets, boxes, depth_maps, tile_width=240)
    every = [f for r in results for f in r["frames"]]
    results.append({"recording": "all", "band": None, "frames": [], **summarise(every)})
    print(_table(results))
    if args.json:
        args.json.write_text(json.dumps({"detector": args.detector, "model": args.model, "results": results},
                                        indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
