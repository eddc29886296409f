r"""A check that needs no pose labels: two rigs that see the same head must agree on how they are rotated.

Usage::

    python benchmarks/relative_rotation.py PAIRS_A PAIRS_B [--model M] [--rotation YAW,PITCH,ROLL] \
        [--distance LO:HI] [--json FILE]

``PAIRS_A`` and ``PAIRS_B`` are the same moments seen by two rectified rigs (frame ``i`` of
one is frame ``i`` of the other), each a dataset folder or ``LEFT_GLOB,RIGHT_GLOB,RIG.json``
(rectified image files of a recording and their rig): a trinocular rig's two pairs, or two pairs
of one camera set. The estimator (no Kalman filter) gives the head's rotation in each
rig's left camera, ``R_A`` and ``R_B``; whatever the head does, ``R_B R_A^T`` is the
rotation from rig A's camera frame to rig B's, fixed by the rigs' mounting. Its angle
from the known relative rotation is the error, per frame where both rigs found the head.

The known rotation comes from ``--rotation`` (yaw about the camera's y axis, then pitch
about x, then roll about z, degrees: the :mod:`stereohead.pose` convention for rig B's
frame in rig A's), or, for rendered datasets, from their recorded camera poses. Render
such a pair of datasets with ``stereohead render ... --orbit DEG`` (the same scenes, the
rig moved about the vertical through the head), with a pan range that keeps the face
within the model's range in both rigs (the second rig sees pan shifted by about ``-DEG``)::

    stereohead render --scenario desk --resolution 640x480 --identities 80:100 --seed 3 --n 40 \
        --pan=-70:70 --out A
    stereohead render --scenario desk --resolution 640x480 --identities 80:100 --seed 3 --n 40 \
        --pan=-70:70 --orbit 20 --out B

The check's error combines the two rigs' own pose errors: it can be no smaller than they are.

Printed: the relative-rotation error (mean, median, 90th percentile, degrees), the same for
the ground-truth poses where the datasets have them (0 up to the labels' rounding: a check
of the check), and each rig's own pan / tilt MAE for context.
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.pose import matrix_to_pose, pose_to_matrix
from stereohead.runtime.estimator import Estimator


def rotation_angle_deg(R: np.ndarray) -> float:
    """The angle of a rotation matrix, degrees."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def relative_rotation(pose_a, pose_b) -> np.ndarray:
    """``R_B R_A^T``: the rotation from rig A's camera frame to rig B's, from the head's pose in each."""
    return pose_to_matrix(*pose_b) @ pose_to_matrix(*pose_a).T


def open_pairs(spec: str):
    """A rig, its frame count and its frames, from a dataset folder or ``LEFT_GLOB,RIGHT_GLOB,RIG.json``.

    Frames are ``(left, right, pose or None, camera_to_world or None)``; image files of a
    recording (rectified) have neither labels nor camera poses.
    """
    from pathlib import Path

    if Path(spec).is_dir():
        ds = open_dataset(spec)
        frames = ((s.left, s.right, s.pose, s.meta.get("camera_to_world")) for s in ds)
        return ds.rig, len(ds), frames
    parts = spec.split(",")
    if len(parts) != 3:
        raise SystemExit(f"{spec!r}: give a dataset folder or LEFT_GLOB,RIGHT_GLOB,RIG.json")
    from stereohead.camera.rigfile import load_rig
    from stereohead.live.sources import ImagePairFrames

    source = ImagePairFrames(parts[0], parts[1])
    return load_rig(parts[2]), len(source), ((f.left, f.right, None, None) for f in source)


def known_rotation(rotation: str | None, ta, tb) -> np.ndarray:
    """Rig A's camera frame to rig B's: from ``--rotation``, else from the two recorded camera poses."""
    if rotation is not None:
        yaw, pitch, roll = (float(x) for x in rotation.split(","))
        # rig B's axes in rig A's frame; the rotation from A's frame to B's is its transpose
        return pose_to_matrix(yaw, pitch, roll).T
    if ta is None or tb is None:
        raise SystemExit("the pairs record no camera poses; give --rotation YAW,PITCH,ROLL")
    return np.asarray(tb)[:3, :3].T @ np.asarray(ta)[:3, :3]


def run(spec_a: str, spec_b: str, model: str | None, rotation: str | None,
        distance: tuple[float, float] | None) -> dict:
    """Estimates through both rigs and the errors of their relative rotation (see the module docstring)."""
    rig_a, n_a, frames_a = open_pairs(spec_a)
    rig_b, n_b, frames_b = open_pairs(spec_b)
    if n_a != n_b:
        raise SystemExit(f"{n_a} frames through rig A but {n_b} through rig B: frame i must be the same moment")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est_a = Estimator.load(model, rig_a, filter=False, distance=distance)
        est_b = Estimator.load(model, rig_b, filter=False, distance=distance)
    errors, truth_errors, angles, per_rig = [], [], [], {"A": [], "B": []}
    found_both, first = 0, None
    for (la, ra_img, pose_a, ta), (lb, rb_img, pose_b, tb) in zip(frames_a, frames_b):
        R_ba = known_rotation(rotation, ta, tb)
        first = R_ba if first is None else first
        angles.append(rotation_angle_deg(R_ba))
        ra, rb = est_a.process(la, ra_img), est_b.process(lb, rb_img)
        if pose_a is not None and pose_b is not None:
            truth_errors.append(rotation_angle_deg(relative_rotation(pose_a, pose_b) @ R_ba.T))
        if not (ra.found and rb.found):
            continue
        found_both += 1
        errors.append(rotation_angle_deg(relative_rotation(ra.raw, rb.raw) @ R_ba.T))
        for name, r, pose in (("A", ra, pose_a), ("B", rb, pose_b)):
            if pose is not None:
                per_rig[name].append(np.abs(np.asarray(r.raw[:2]) - np.asarray(pose[:2])))
    e = np.asarray(errors)
    out = {"frames": n_a, "found_both": found_both,
           "error_deg": {"mean": float(e.mean()) if e.size else None, "median": float(np.median(e)) if e.size else None,
                         "p90": float(np.percentile(e, 90)) if e.size else None},
           "truth_error_deg": float(np.mean(truth_errors)) if truth_errors else None,
           "known_angle_deg": float(np.mean(angles)) if angles else None,
           "known_rotation_pose": None if first is None else
           [round(float(x), 3) for x in matrix_to_pose(first.T).as_array()]}
    for name, rows in per_rig.items():
        if rows:
            mae = np.mean(rows, axis=0)
            out[f"rig_{name}_pan_tilt_mae"] = [float(mae[0]), float(mae[1])]
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs_a", help="rig A's frames: a dataset folder, or LEFT_GLOB,RIGHT_GLOB,RIG.json")
    ap.add_argument("pairs_b", help="rig B's frames, the same moments, in the same order")
    ap.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    ap.add_argument("--rotation", default=None, metavar="YAW,PITCH,ROLL",
                    help="rig B's frame in rig A's, degrees (default: from the datasets' camera poses)")
    ap.add_argument("--distance", default=None, metavar="LO:HI", help="camera-to-head band for the estimator")
    ap.add_argument("--json", default=None, help="also write the result to this JSON file")
    args = ap.parse_args(argv)
    distance = None if args.distance is None else tuple(float(x) for x in args.distance.split(":"))
    out = run(args.pairs_a, args.pairs_b, args.model, args.rotation, distance)
    err = out["error_deg"]
    print(f"{out['frames']} frames, head found by both rigs in {out['found_both']}; known relative rotation "
          f"{out['known_angle_deg']:.1f} deg (first frame: rig B at pan/tilt/roll {out['known_rotation_pose']})")
    if err["mean"] is not None:
        print(f"relative-rotation error: mean {err['mean']:.2f}, median {err['median']:.2f}, "
              f"90th percentile {err['p90']:.2f} deg")
    if out["truth_error_deg"] is not None:
        print(f"same check on the ground-truth poses: {out['truth_error_deg']:.3f} deg")
    for name in ("A", "B"):
        if f"rig_{name}_pan_tilt_mae" in out:
            pan, tilt = out[f"rig_{name}_pan_tilt_mae"]
            print(f"rig {name} alone: pan / tilt MAE {pan:.2f} / {tilt:.2f} deg")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
