"""Middlebury (v2) bad-1 scores of :mod:`stereohead.frontend.stereo` against plain OpenCV, and its speed.

Usage::

    python benchmarks/middlebury.py [--data PATH] [--out docs/middlebury.png]

Data: ``<data>/<scene>/{left,right,groundtruth,nonocc}.png`` and ``disparity_scale.txt``
for tsukuba, venus, teddy and cones (see shared/data/README.md); the default is
``../shared/data/middlebury`` beside the repository, else /work/shared/data/middlebury.

Score: "bad-1", the share of non-occluded pixels with known truth whose disparity
is off by more than 1 px; a pixel without disparity counts as bad.

* reference: plain OpenCV as the data README measured it (StereoSGBM 3-way, block 5,
  P1=200, P2=800, uniqueness 10, speckle 100/2, images read as gray; StereoBM block 9),
  recomputed here, next to the README's figure;
* ours: ``compute_disparity`` with ``StereoSettings(fill_invalid=True)`` (the estimator's
  defaults plus Middlebury's dense-evaluation fill), and StereoBM block 9 the same way;
  "valid" is the share of evaluated pixels that had a disparity before filling, and
  "on valid" the bad-1 over those pixels alone.

Search range, one rule for every scene and matcher: the largest true disparity rounded up
to a multiple of 16, plus 16 (a user's known depth range with one step of margin). It is
also the range under which the README's reference figures were measured: they are
reproduced to 0.05 %.

Speed: CPU ms per 320x240 pair (tsukuba scaled down, search range 64 as on the robot) with
OpenCV on one thread, for the matcher alone and for the whole ``compute_disparity`` on gray
and on RGB input, for each setting tried. Exit status 1 when one of our SGBM scores is worse than its reference.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from stereohead.frontend.stereo import StereoSettings, _matcher, bad_pixel_rate, compute_disparity

SCENES = ("tsukuba", "venus", "teddy", "cones")
REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "middlebury"
FALLBACK_DATA = Path("/work/shared/data/middlebury")
#: bad-1 (%) on non-occluded pixels from shared/data/README.md.
README_SGBM = {"tsukuba": 8.4, "venus": 9.8, "teddy": 20.7, "cones": 16.5}
README_BM = {"tsukuba": 19.7, "venus": 21.1, "teddy": 32.0, "cones": 23.7}
BM_BLOCK = 9
TIMING_SIZE = (320, 240)
TIMING_RANGE = 64
TIMING_REPEATS = 50

#: Settings tried for the defaults (label -> settings); the first is the default.
CANDIDATES = {
    "default (sgbm 3way, gray, block 5)": StereoSettings(),
    "sgbm 3way colour": StereoSettings(use_colour=True),
    "sgbm 3way block 3": StereoSettings(block_size=3),
    "sgbm 3way block 7": StereoSettings(block_size=7),
    "sgbm 5-path (mode sgbm)": StereoSettings(sgbm_mode="sgbm"),
    "sgbm 8-path (mode hh)": StereoSettings(sgbm_mode="hh"),
    "sgbm 4-path (mode hh4)": StereoSettings(sgbm_mode="hh4"),
    f"bm block {BM_BLOCK}": StereoSettings(method="bm", block_size=BM_BLOCK),
}


@dataclass(frozen=True)
class Scene:
    """One Middlebury scene: RGB pair, true disparity in px (0 = unknown), non-occluded mask."""

    name: str
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    nonocc: np.ndarray


def default_data_dir() -> Path:
    """``../shared/data/middlebury`` beside the repository, else the workplace copy."""
    return DEFAULT_DATA if DEFAULT_DATA.is_dir() else FALLBACK_DATA


def _read(path: Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise FileNotFoundError(f"cannot read {path}")
    return image


def load_scene(data_dir: Path, name: str) -> Scene:
    """Read one scene from ``data_dir/name`` (images as RGB, truth divided by its scale)."""
    folder = Path(data_dir) / name
    scale = float((folder / "disparity_scale.txt").read_text().strip())
    left = cv2.cvtColor(_read(folder / "left.png", cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    right = cv2.cvtColor(_read(folder / "right.png", cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    truth = _read(folder / "groundtruth.png", cv2.IMREAD_GRAYSCALE).astype(np.float32) / scale
    nonocc = _read(folder / "nonocc.png", cv2.IMREAD_GRAYSCALE) > 127
    return Scene(name, left, right, truth, nonocc)


def search_range(truth: np.ndarray) -> int:
    """The benchmark's one search-range rule: max true disparity rounded up to 16, plus 16."""
    return 16 * math.ceil(float(truth.max()) / 16) + 16


def reference_disparity(data_dir: Path, scene: Scene, method: str) -> np.ndarray:
    """Plain OpenCV with the README's reference settings; float32 px, NaN where invalid."""
    folder = Path(data_dir) / scene.name
    gray_left = _read(folder / "left.png", cv2.IMREAD_GRAYSCALE)
    gray_right = _read(folder / "right.png", cv2.IMREAD_GRAYSCALE)
    nd = search_range(scene.truth)
    if method == "sgbm":
        matcher = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=nd, blockSize=5, P1=200, P2=800, uniquenessRatio=10,
            speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )
    else:
        matcher = cv2.StereoBM_create(numDisparities=nd, blockSize=BM_BLOCK)
    disparity = matcher.compute(gray_left, gray_right).astype(np.float32) / 16.0
    disparity[disparity < 0] = np.nan
    return disparity


def score_ours(scene: Scene, settings: StereoSettings) -> dict:
    """bad-1 (%) of ``settings`` plus fill on one scene, the valid share and bad-1 on valid pixels."""
    dense = compute_disparity(scene.left, scene.right, settings=replace(
        settings, max_disparity=search_range(scene.truth), fill_invalid=True))
    matched = compute_disparity(scene.left, scene.right, settings=replace(
        settings, max_disparity=search_range(scene.truth), fill_invalid=False)).valid
    evaluated = scene.nonocc & (scene.truth > 0)
    return {
        "bad": 100 * bad_pixel_rate(dense.disparity, scene.truth, scene.nonocc),
        "valid": 100 * matched[evaluated].mean(),
        "bad_valid": 100 * bad_pixel_rate(dense.disparity, scene.truth, scene.nonocc & matched),
        "disparity": dense.disparity,
    }


def _min_ms_interleaved(*calls, repeats: int = TIMING_REPEATS) -> list[float]:
    """Best-of-``repeats`` CPU ms of each call, alternated so that load from other jobs hits all alike.

    CPU time of this process, not wall time: on a shared machine a descheduled call would
    otherwise be charged for other jobs' time; with OpenCV on one thread the two agree when idle.
    """
    for fn in calls:
        fn()  # the first call builds the matcher
    best = [math.inf] * len(calls)
    for _ in range(repeats):
        for slot, fn in enumerate(calls):
            start = time.process_time()
            fn()
            best[slot] = min(best[slot], time.process_time() - start)
    return [1000 * b for b in best]


def time_settings(scene: Scene, settings: StereoSettings) -> tuple[float, float, float]:
    """CPU ms per 320x240 pair: (cv2 matcher alone, compute_disparity on the gray pair, on the RGB pair).

    The gray figure is NaN for colour matching, which needs RGB. Gray input isolates what
    compute_disparity adds to the match (NaN conversion, confidence); RGB adds the gray conversion.
    """
    left = cv2.resize(scene.left, TIMING_SIZE, interpolation=cv2.INTER_AREA)
    right = cv2.resize(scene.right, TIMING_SIZE, interpolation=cv2.INTER_AREA)
    settings = replace(settings, max_disparity=TIMING_RANGE)
    gray = (cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY))
    pair = (left, right) if settings.use_colour else gray
    # The very (cached) matcher compute_disparity calls, so "cv2 ms" is its share of ours.
    matcher = _matcher(settings, pair[0].shape)
    calls = [lambda: matcher.compute(*pair), lambda: compute_disparity(left, right, settings=settings)]
    if not settings.use_colour:
        calls.append(lambda: compute_disparity(*gray, settings=settings))
    ms = _min_ms_interleaved(*calls)
    return ms[0], (ms[2] if len(ms) > 2 else math.nan), ms[1]


def plot(scenes: list[Scene], ours: dict, out: Path) -> None:
    """Left image, ground truth and our filled disparity, one row per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(scenes), 3, figsize=(10, 2.8 * len(scenes)), squeeze=False)
    for row, scene in zip(axes, scenes):
        truth = np.where(scene.truth > 0, scene.truth, np.nan)
        vmax = float(np.nanmax(truth))
        row[0].imshow(scene.left)
        row[0].set_title(scene.name)
        row[1].imshow(truth, cmap="viridis", vmin=0, vmax=vmax)
        row[1].set_title("ground truth")
        image = row[2].imshow(ours[scene.name]["disparity"], cmap="viridis", vmin=0, vmax=vmax)
        row[2].set_title(f"ours (filled): bad-1 {ours[scene.name]['bad']:.1f} %")
        fig.colorbar(image, ax=row[2], fraction=0.046, label="disparity (px)")
        for ax in row:
            ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=64)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="folder with one subfolder per scene")
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "docs" / "middlebury.png", help="figure to write")
    args = ap.parse_args(argv)
    data_dir = args.data if args.data is not None else default_data_dir()
    if not data_dir.is_dir():
        raise SystemExit(f"no Middlebury data at {data_dir} (pass --data)")
    cv2.setNumThreads(1)  # timings and scores as on the robot: one core

    scenes = [load_scene(data_dir, name) for name in SCENES]
    default = StereoSettings()
    bm = StereoSettings(method="bm", block_size=BM_BLOCK)
    ours = {s.name: score_ours(s, default) for s in scenes}
    ours_bm = {s.name: score_ours(s, bm) for s in scenes}

    print("Middlebury v2, bad-1 (%) on non-occluded pixels; ours = compute_disparity(fill_invalid=True)")
    print(f"search range per scene: ceil16(max truth) + 16; defaults: {default.to_dict()}")
    header = (f"{'scene':<9}{'range':>6} | {'SGBM ref':>8}{'README':>7}{'ours':>7}{'valid':>7}{'on val':>7}"
              f" | {'BM ref':>7}{'README':>7}{'ours':>7}{'valid':>7}{'on val':>7} | ok")
    print(header)
    print("-" * len(header))
    failed = []
    for scene in scenes:
        evaluated = scene.nonocc
        ref = 100 * bad_pixel_rate(reference_disparity(data_dir, scene, "sgbm"), scene.truth, evaluated)
        ref_bm = 100 * bad_pixel_rate(reference_disparity(data_dir, scene, "bm"), scene.truth, evaluated)
        o, b = ours[scene.name], ours_bm[scene.name]
        ok = o["bad"] <= min(ref, README_SGBM[scene.name])
        if not ok:
            failed.append(scene.name)
        print(f"{scene.name:<9}{search_range(scene.truth):>6} | {ref:>8.1f}{README_SGBM[scene.name]:>7.1f}"
              f"{o['bad']:>7.1f}{o['valid']:>7.1f}{o['bad_valid']:>7.1f}"
              f" | {ref_bm:>7.1f}{README_BM[scene.name]:>7.1f}{b['bad']:>7.1f}{b['valid']:>7.1f}"
              f"{b['bad_valid']:>7.1f} | {'yes' if ok else 'NO'}")

    print()
    print(f"Settings tried: bad-1 (%) with fill, and CPU ms per {TIMING_SIZE[0]}x{TIMING_SIZE[1]} pair "
          f"(range {TIMING_RANGE}, 1 thread, best of {TIMING_REPEATS})")
    header = (f"{'setting':<36}" + "".join(f"{name:>9}" for name in SCENES)
              + f"{'cv2 ms':>9}{'gray ms':>9}{'extra':>7}{'RGB ms':>9}")
    print(header)
    print("-" * len(header))
    timing_scene = scenes[0]
    for label, settings in CANDIDATES.items():
        scores = [score_ours(s, settings)["bad"] for s in scenes]
        cv2_ms, gray_ms, rgb_ms = time_settings(timing_scene, settings)
        extra = "n/a" if math.isnan(gray_ms) else f"{100 * (gray_ms - cv2_ms) / cv2_ms:.0f}%"
        gray_text = "n/a" if math.isnan(gray_ms) else f"{gray_ms:.2f}"
        print(f"{label:<36}" + "".join(f"{v:>9.1f}" for v in scores)
              + f"{cv2_ms:>9.2f}{gray_text:>9}{extra:>7}{rgb_ms:>9.2f}")
    print("cv2 ms: the matcher alone on the gray (colour: RGB) pair; gray/RGB ms: compute_disparity "
          "on that input; extra: what compute_disparity adds to the match (gray input)")

    plot(scenes, ours, args.out)
    print(f"\nwrote {args.out}")
    if failed:
        print(f"worse than the reference: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
