"""Live-path speed: a side-by-side video in, poses out (decode, rectify, estimate, write), frames/s end to end.

Writes the pairs of a rendered dataset as one side-by-side mp4 (OpenCV's mp4v,
the dataset's frames repeated up to ``--frames``) and a rig file whose
calibration is the renders' own camera (no distortion: the rectification maps
are identities, but ``cv2.remap`` costs the same on any map), then runs what
``stereohead estimate --side-by-side-video V --rig rig.json`` runs and times
it from the first frame decoded to the last row written. The estimator's own
share comes from the CSV's ``ms`` column; the rest is decoding, splitting,
colour conversion, rectification and writing.

    python benchmarks/live_speed.py DATASET [--model M | --synthetic-model DIR] [--frames 120] [--view-save F.rrd]

``--synthetic-model DIR`` trains (once) a net of the README's CNN recipe shape
(256 units, mirror and shift averaging: 18 network passes a frame) on synthetic
patterns: its angles mean nothing, its cost is the recipe's.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import cv2
import numpy as np

from stereohead import Estimator
from stereohead.camera.rigfile import StereoCalibration, save_rig
from stereohead.data.renders import open_dataset
from stereohead.live.capture import live_rig, side_by_side_video_frames
from stereohead.live.outputs import run_estimator


def write_side_by_side(dataset, path: Path, frames: int) -> None:
    w, h = dataset.rig.width, dataset.rig.height
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (2 * w, h))
    for i in range(frames):
        s = dataset[i % len(dataset)]
        writer.write(np.ascontiguousarray(np.hstack([s.left, s.right])[..., ::-1]))
    writer.release()


def synthetic_model(folder: Path, kind: str) -> Path:
    if (folder / "model.json").is_file():
        return folder
    from stereohead.train.config import TrainConfig
    from stereohead.train.core import train_pose_model
    from stereohead.train.io import save_model
    from stereohead.train.synthetic import synthetic_patterns

    d = synthetic_patterns(400, kind=kind, n_identities=8)
    config = TrainConfig(inputs=kind, network="cnn", hidden=256, epochs=1, optimizer="adam", lr=0.002,
                         loss="l1", loss_units="degrees", shift=2, mirror=True, mirror_average=True,
                         shift_average=1, val_identities=0.25)
    return save_model(train_pose_model(d["patterns"], d["pose"], d["identity"], config), folder)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", help="rendered dataset (e.g. a 640x480 sequence)")
    ap.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    ap.add_argument("--synthetic-model", default=None,
                    help="train (once) a recipe-shaped net on synthetic patterns here")
    ap.add_argument("--kind", default="depth+gray", help="pattern kind of the synthetic model")
    ap.add_argument("--frames", type=int, default=120, help="frames in the video (the dataset's, repeated)")
    ap.add_argument("--work", default=None, help="folder for the video, rig and CSV (default: DATASET-live)")
    ap.add_argument("--threads", type=int, default=1, help="network threads")
    ap.add_argument("--view-save", default=None, metavar="F.rrd", help="also log the Rerun live view to this file")
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    work = Path(args.work or f"{str(args.dataset).rstrip('/')}-live")
    work.mkdir(parents=True, exist_ok=True)
    video, rig_path, out = work / "sbs.mp4", work / "rig.json", work / "poses.csv"
    write_side_by_side(ds, video, args.frames)
    save_rig(rig_path, ds.rig, StereoCalibration.from_rig(ds.rig))
    model = synthetic_model(Path(args.synthetic_model), args.kind) if args.synthetic_model else args.model
    rig, calibration = live_rig(rig_path, rectified=False)
    assert calibration is not None
    source = side_by_side_video_frames(video, rig, calibration=calibration)
    t0 = time.perf_counter()
    n_read = sum(1 for _ in source)  # decode, split, colour, rectify alone
    read_fps = n_read / (time.perf_counter() - t0)
    source.close()
    est = Estimator.load(model, rig, threads=args.threads)
    source = side_by_side_video_frames(video, rig, calibration=calibration)
    t0 = time.perf_counter()
    view = None
    if args.view_save:
        from stereohead.live.view import RerunView

        view = RerunView(rig, save=args.view_save, max_disparity=est.frontend.stereo.num_disparities)
    stats = run_estimator(est, source, out, fps=25.0, progress=False, view=view)
    wall = time.perf_counter() - t0
    if stats["error"]:
        raise SystemExit(stats["error"])
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    est_ms = sum(float(r["ms"]) for r in rows)
    n = stats["frames"]
    load = os.getloadavg()[0]
    print(f"{video} ({ds.rig.width}x{ds.rig.height} per camera, {n} frames), model "
          f"{model or 'recommended'} ({est.backend}){', Rerun view saved' if view else ''}; "
          f"load average {load:.1f} on {os.cpu_count()} cores")
    print(f"end to end: {n / wall:.1f} frames/s ({1e3 * wall / n:.1f} ms a frame): estimator "
          f"{est_ms / n:.1f} ms, decode + rectify + write {(1e3 * wall - est_ms) / n:.1f} ms; "
          f"head found in {stats['found']} of {n}")
    print(f"the source alone (decode, split, colour, rectify; no estimator): {read_fps:.1f} frames/s")


if __name__ == "__main__":
    main()
