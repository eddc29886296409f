"""Validating the full estimator on rendered datasets: the gate a model passes before a real camera.

:func:`run_estimator_on` runs :class:`stereohead.Estimator` (its own disparity,
detection, crops and Kalman filter; no ground truth inside) over rendered
datasets and keeps, per frame, its answer beside the ground truth.
:func:`summarize_frames` scores that: MAE and RMSE per angle, the paper's
direction recognition rates (share of pan errors under 10 and 20 deg), the
detection rate, per group (dataset, lighting, lux, scenario, distance band,
identity, a hand at the face or not), the Kalman filter on and off with its frame-to-frame jitter on
sequences, and speed. Frames without an answer are never dropped: they count
against the detection rate and as failures in the recognition rates, and MAE is
over the frames that have an answer (their number is reported beside it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm.auto import tqdm

from stereohead.frontend.aim import box_ray_angles
from stereohead.frontend.detect.base import box_iou
from stereohead.pose import ANGLES
from stereohead.scenes.poses import SEQUENCE_SAMPLERS

__all__ = ["FrameRecords", "run_estimator_on", "summarize_frames", "distance_label", "DISTANCE_EDGES", "GROUPS",
           "IOU_FOUND"]

#: A detection counts as the head when its box overlaps the true head box this much (IoU).
IOU_FOUND = 0.5
#: Distance bands (metres, true head depth) of the breakdown.
#: Edges (m) of the head-depth groups of a validation report: desk, arm's length, portrait, robot.
DISTANCE_EDGES = (0.0, 0.8, 1.5, 2.5, 3.5, 4.5, math.inf)
GROUPS = ("dataset", "lighting", "lux", "scenario", "distance", "identity", "hands")


def distance_label(depth_m: float) -> str:
    """The :data:`DISTANCE_EDGES` group of a head depth, e.g. ``"2.5-3.5 m"``."""
    for lo, hi in zip(DISTANCE_EDGES[:-1], DISTANCE_EDGES[1:]):
        if lo <= depth_m < hi:
            return f"<{hi:g} m" if lo == 0 else (f">={lo:g} m" if math.isinf(hi) else f"{lo:g}-{hi:g} m")
    return "unknown"


@dataclass
class FrameRecords:
    """Per-frame answers of the estimator beside the truth, as parallel arrays (see :func:`run_estimator_on`)."""

    truth: np.ndarray                 # (N, 3) degrees
    estimate: np.ndarray              # (N, 3) filtered (NaN: no answer)
    raw: np.ndarray                   # (N, 3) this frame's own angles (filter off; NaN: no head)
    found: np.ndarray                 # (N,) bool: a head was detected
    predicted: np.ndarray             # (N,) bool: the filter bridged a dropout
    iou: np.ndarray                   # (N,) IoU of the detection with the true head box (0 if none)
    ray: np.ndarray                   # (N, 2) azimuth, elevation of the detected box's centre, deg (NaN if none)
    ms: np.ndarray                    # (N,) milliseconds per frame
    timings: dict                     # stage -> (N,) milliseconds
    labels: dict                      # group -> (N,) labels
    sequence: np.ndarray              # (N,) int: sequence id within its dataset
    is_sequence: np.ndarray           # (N,) bool: frame of a rendered sequence (the filter carries over)
    datasets: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.truth)


def hands_label(meta: dict) -> str:
    """``"hand at face"`` for a whole person with a hand at the face, else ``"no hand"``."""
    posture = meta.get("posture") or {}
    return "hand at face" if posture.get("gesture") else "no hand"


def _head_depth(sample) -> float:
    z = sample.depth[sample.mask]
    z = z[np.isfinite(z)]
    return float(np.median(z)) if len(z) else math.nan


def run_estimator_on(estimator_for, datasets: Sequence, progress: bool = True) -> FrameRecords:
    """Run the estimator over rendered datasets, keeping its answer and the truth per frame.

    Parameters
    ----------
    estimator_for : callable
        ``estimator_for(rig) -> Estimator`` (one per dataset: each has its rig).
    datasets : sequence of RenderDataset
        Opened with :func:`stereohead.open_dataset`. The estimator is reset
        at every new sequence (so random poses are each scored alone).
    progress : bool
        tqdm bar over all frames.
    """
    cols: dict[str, list] = {k: [] for k in ("truth", "estimate", "raw", "found", "predicted", "iou", "ray", "ms",
                                              "sequence", "is_sequence")}
    timings: dict[str, list] = {}
    labels: dict[str, list] = {g: [] for g in GROUPS}
    for ds in datasets:
        ds.require_full_frames("the full estimator")
    total = sum(len(ds) for ds in datasets)
    bar = tqdm(total=total, desc="validate", unit="frame", disable=not progress, dynamic_ncols=True)
    names = []
    for ds in datasets:
        name = Path(ds.path).name
        names.append(name)
        est = estimator_for(ds.rig)
        rendered_sequences = ds.manifest["settings"].get("sampler") in SEQUENCE_SAMPLERS
        last = None
        for i in range(len(ds)):
            s = ds[i]
            if s.sequence != last:
                est.reset()
                last = s.sequence
            r = est.process(s.left, s.right)
            cols["truth"].append(np.asarray(s.pose, np.float64))
            cols["estimate"].append(r.angles)
            cols["raw"].append(r.raw)
            cols["found"].append(r.found)
            cols["predicted"].append(r.predicted)
            cols["iou"].append(box_iou(r.box, s.head_box) if r.found and s.head_box[0] >= 0 else 0.0)
            cols["ray"].append(box_ray_angles(ds.rig, r.box) if r.found else (math.nan, math.nan))
            cols["ms"].append(r.ms)
            cols["sequence"].append(s.sequence)
            cols["is_sequence"].append(rendered_sequences)
            for k, v in r.timings.items():
                timings.setdefault(k, []).append(v)
            for g, v in (("dataset", name), ("lighting", s.lighting), ("lux", f"{s.lux:g}"),
                         ("scenario", s.scenario), ("distance", distance_label(_head_depth(s))),
                         ("identity", str(s.identity)), ("hands", hands_label(s.meta))):
                labels[g].append(v)
            bar.update(1)
    bar.close()
    n = len(cols["truth"])

    def as3(k):
        return np.array(cols[k], np.float64).reshape(n, 3)

    return FrameRecords(
        truth=as3("truth"), estimate=as3("estimate"), raw=as3("raw"), found=np.array(cols["found"], bool),
        predicted=np.array(cols["predicted"], bool), iou=np.array(cols["iou"], np.float64),
        ray=np.array(cols["ray"], np.float64).reshape(n, 2),
        ms=np.array(cols["ms"], np.float64), timings={k: np.array(v) for k, v in timings.items()},
        labels={g: np.array(v) for g, v in labels.items()}, sequence=np.array(cols["sequence"]),
        is_sequence=np.array(cols["is_sequence"], bool), datasets=names)


def _score(estimate: np.ndarray, truth: np.ndarray, found: np.ndarray, iou: np.ndarray) -> dict:
    """The figures of one set of frames (see the module docstring for how misses count)."""
    n = len(truth)
    answered = np.isfinite(estimate[:, 0])
    errors = estimate - truth
    out = {"n_frames": int(n), "n_answered": int(answered.sum()),
           "detection_rate": float(np.mean(found & (iou >= IOU_FOUND))) if n else math.nan,
           "false_detection_rate": float(np.mean(found & (iou < IOU_FOUND))) if n else math.nan,
           "miss_rate": float(np.mean(~found)) if n else math.nan}
    for k, a in enumerate(ANGLES):
        e = errors[answered, k]
        e = e[np.isfinite(e)]
        out[f"{a}_mae"] = float(np.mean(np.abs(e))) if len(e) else math.nan
        out[f"{a}_rmse"] = float(np.sqrt(np.mean(e ** 2))) if len(e) else math.nan
    pan_err = np.where(answered, np.abs(errors[:, 0]), np.inf)
    out["drr10"] = float(np.mean(pan_err < 10.0)) if n else math.nan
    out["drr20"] = float(np.mean(pan_err < 20.0)) if n else math.nan
    return out


def _jitter(angles: np.ndarray, sequence: np.ndarray) -> float:
    """Mean |change of pan| between consecutive frames of the same sequence that both have an answer."""
    same = sequence[1:] == sequence[:-1]
    d = np.abs(np.diff(angles[:, 0]))[same]
    d = d[np.isfinite(d)]
    return float(np.mean(d)) if len(d) else math.nan


def summarize_frames(rec: FrameRecords) -> dict:
    """All figures of a validation run (what ``metrics.json`` holds).

    Returns
    -------
    dict
        The overall figures (:func:`_score` keys: ``pan_mae``, ``tilt_mae``,
        ``roll_mae``, RMSEs, ``drr10``, ``drr20``, ``detection_rate``, ...),
        ``groups`` (group -> value -> the same figures), ``random_poses`` (the
        same figures, pooled over the frames that are not of rendered sequences:
        each scored alone; only when there are some), ``sequences`` (Kalman on
        and off: MAE, jitter, answered frames; only frames of rendered sequences),
        ``speed`` (ms per frame, frames/s, share of time per stage).
    """
    out = _score(rec.estimate, rec.truth, rec.found, rec.iou)
    out["groups"] = {}
    for g in GROUPS:
        labels = rec.labels[g]
        out["groups"][g] = {str(v): _score(rec.estimate[labels == v], rec.truth[labels == v], rec.found[labels == v],
                                           rec.iou[labels == v]) for v in sorted(set(labels.tolist()))}
    seq = rec.is_sequence
    if (~seq).any():
        out["random_poses"] = _score(rec.estimate[~seq], rec.truth[~seq], rec.found[~seq], rec.iou[~seq])
    if seq.any():
        on = _score(rec.estimate[seq], rec.truth[seq], rec.found[seq], rec.iou[seq])
        off = _score(rec.raw[seq], rec.truth[seq], rec.found[seq], rec.iou[seq])
        on["jitter_pan"] = _jitter(rec.estimate[seq], rec.sequence[seq])
        off["jitter_pan"] = _jitter(rec.raw[seq], rec.sequence[seq])
        on["n_predicted"] = int(rec.predicted[seq].sum())
        out["sequences"] = {"kalman": on, "no_filter": off}
    total = float(np.sum(rec.ms))
    out["speed"] = {"ms_per_frame": float(np.mean(rec.ms)) if len(rec) else math.nan,
                    "frames_per_s": len(rec) / (total / 1e3) if total > 0 else math.nan,
                    "share": {k: float(np.sum(v) / total) for k, v in rec.timings.items()} if total > 0 else {}}
    out["speed_by_dataset"] = {}
    for name in rec.datasets:
        sel = rec.labels["dataset"] == name
        ms = rec.ms[sel]
        out["speed_by_dataset"][name] = {"ms_per_frame": float(np.mean(ms)) if len(ms) else math.nan,
                                         "frames_per_s": 1e3 / float(np.mean(ms)) if len(ms) else math.nan}
    return out
