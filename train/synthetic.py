"""Synthetic head patterns: a smooth, known pose -> pattern mapping for tests and benchmarks.

Real pattern datasets come from rendered stereo pairs (:mod:`stereohead.patterns`);
these stand in where a test must run in seconds or a benchmark needs 50,000
patterns of the real size. Each pattern shows an ellipsoid-like head seen
orthographically: the visible hemisphere of a sphere (stretched per identity in
the image) whose surface points are rotated back into the head frame with the
package's pose convention, so features fixed on the head (nose bump, eyes, mouth,
hair line) move with pan, tilt and roll as on a real head. Identities differ in
head proportions, feature placement, skin and hair brightness, so a model must
generalise to unseen identities, as with real data.
"""

from __future__ import annotations

import numpy as np

from stereohead.frontend.pattern import CHANNELS, PATTERN_HEIGHT, PATTERN_WIDTH, select_channels
from stereohead.pose import pose_to_matrix
from stereohead.scenes.poses import PoseRanges

__all__ = ["synthetic_patterns"]

_CHUNK = 4096  # samples rendered at once: bounds the (chunk, 768, 3) temporaries


def _unit(v: np.ndarray) -> np.ndarray:
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _identity_looks(identities: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """Per-sample appearance parameters; identity k looks the same in every call with ``seed``."""
    rows = []
    for k in identities:
        rng = np.random.default_rng([seed, int(k), 0x1D])
        rows.append(np.concatenate([
            rng.uniform([0.80, 0.85], [0.95, 1.0]),   # half width, half height of the silhouette
            rng.uniform(0.25, 0.40, 1),               # eye half spacing (head-frame x)
            rng.uniform(0.10, 0.25, 1),               # eye height above the nose
            rng.uniform(0.45, 0.85, 1),               # skin brightness
            rng.uniform(0.05, 0.35, 1),               # hair brightness
            rng.uniform(0.35, 0.65, 1),               # hair line (head-frame up component)
            rng.uniform(0.15, 0.30, 1),               # nose bump depth
        ]))
    names = ("half_width", "half_height", "eye_x", "eye_y", "skin", "hair", "hair_line", "nose")
    table = np.array(rows, np.float32).reshape(len(identities), len(names))
    return dict(zip(names, table.T))


def _render(rotations: np.ndarray, looks: dict[str, np.ndarray], shift: np.ndarray,
            noise: np.ndarray) -> np.ndarray:
    """Depth and gray channels (N, 2, H, W) of heads with the given rotations and looks."""
    n = len(rotations)
    v, u = np.meshgrid((np.arange(PATTERN_HEIGHT, dtype=np.float32) + 0.5) / PATTERN_HEIGHT * 2 - 1,
                       (np.arange(PATTERN_WIDTH, dtype=np.float32) + 0.5) / PATTERN_WIDTH * 2 - 1, indexing="ij")
    su = (u - shift[:, 0, None, None]) / looks["half_width"][:, None, None]
    sv = (v - shift[:, 1, None, None]) / looks["half_height"][:, None, None]
    rho2 = su ** 2 + sv ** 2
    head = rho2 < 1.0
    facing = np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0))          # -z of the sphere point, camera frame
    # Outside the silhouette the points are pulled onto the rim, keeping every q a unit vector.
    rim = np.maximum(np.sqrt(rho2), 1.0)
    camera_points = np.stack([su / rim, sv / rim, -facing], axis=-1).reshape(n, -1, 3)
    # Head-frame direction of each visible surface point: R^T p (R maps head to camera), as rows: p @ R.
    q = np.matmul(camera_points, rotations).reshape(n, PATTERN_HEIGHT, PATTERN_WIDTH, 3)

    zeros = np.zeros(n, np.float32)
    eye_l = _unit(np.stack([-looks["eye_x"], 0.05 - looks["eye_y"], zeros - 0.9], axis=-1))
    features = np.stack([                                     # (n, 3, 4): nose, left eye, right eye, mouth
        _unit(np.stack([zeros, zeros + 0.05, zeros - 1.0], axis=-1)), eye_l,
        eye_l * np.array([-1.0, 1.0, 1.0], np.float32),
        _unit(np.stack([zeros, zeros + 0.45, zeros - 0.85], axis=-1))], axis=-1)
    # Both are unit vectors, so |q - c|^2 = 2 - 2 q.c: one matmul for all feature distances.
    distance2 = 2.0 - 2.0 * np.matmul(q.reshape(n, -1, 3), features).reshape(n, PATTERN_HEIGHT, PATTERN_WIDTH, 4)
    nose, eye_left, eye_right, mouth = np.moveaxis(
        np.exp(-distance2 / (2 * np.array([0.15, 0.09, 0.09, 0.12], np.float32) ** 2)), -1, 0)
    depth = 0.35 + 0.45 * facing + looks["nose"][:, None, None] * nose
    gray = looks["skin"][:, None, None] * (0.55 + 0.45 * facing)
    gray = gray * (1 - 0.7 * eye_left) * (1 - 0.7 * eye_right) * (1 - 0.5 * mouth)
    hair = (-q[..., 1] > looks["hair_line"][:, None, None]) | (q[..., 2] > 0.3)
    gray = np.where(hair, looks["hair"][:, None, None], gray)
    patterns = np.stack([depth, gray], axis=1) + noise
    return np.where(head[:, None], np.clip(patterns, 0.0, 1.0), 0.0).astype(np.float32)


def synthetic_patterns(n: int, *, kind: str = "depth+gray", n_identities: int = 20, seed: int = 0,
                       noise: float = 0.02, jitter: float = 0.04,
                       ranges: PoseRanges = PoseRanges()) -> dict[str, np.ndarray]:
    """Synthetic head patterns with uniformly random poses.

    Parameters
    ----------
    n : int
        Number of patterns.
    kind : {"gray", "depth", "depth+gray"}
        Channels returned, in the order of :data:`stereohead.frontend.pattern.KINDS`.
    n_identities : int
        Identities ``0 .. n_identities - 1``, assigned round-robin.
    seed : int
        Everything (poses, looks, noise) is a pure function of the arguments.
    noise : float
        Standard deviation of the pixel noise (pattern units).
    jitter : float
        Standard deviation of the head's offset in the crop, as a share of the
        half width (a detector's imprecision).
    ranges : PoseRanges
        Poses are uniform over these ranges.

    Returns
    -------
    dict
        ``patterns`` (n, C, 32, 24) float32 in [0, 1], ``pose`` (n, 3) float32 pan,
        tilt, roll in degrees, ``identity`` (n,) int64 -- the names of
        ``PatternDataset.arrays``.
    """
    n, n_identities = int(n), int(n_identities)
    if n < 0 or n_identities < 1:
        raise ValueError(f"need n >= 0 and n_identities >= 1, got n={n}, n_identities={n_identities}")
    bounds = ranges.as_array()
    rng = np.random.default_rng([seed, n, 0x5EED])
    pose = rng.uniform(bounds[:, 0], bounds[:, 1], (n, 3))
    identity = np.arange(n, dtype=np.int64) % n_identities
    shift = rng.normal(0.0, jitter, (n, 2))
    looks_by_id = _identity_looks(np.arange(n_identities), seed)
    both = np.empty((n, len(CHANNELS), PATTERN_HEIGHT, PATTERN_WIDTH), np.float32)
    for start in range(0, n, _CHUNK):
        part = slice(start, min(start + _CHUNK, n))
        rotations = np.array([pose_to_matrix(*p) for p in pose[part]], np.float32).reshape(-1, 3, 3)
        looks = {k: v[identity[part]] for k, v in looks_by_id.items()}
        pixel_noise = rng.normal(0.0, noise, both[part].shape).astype(np.float32)
        # _render draws channels in the storage order ("depth", "gray").
        both[part] = _render(rotations, looks, shift[part].astype(np.float32), pixel_noise)
    patterns = np.ascontiguousarray(select_channels(both, kind, stored=CHANNELS))
    return {"patterns": patterns, "pose": pose.astype(np.float32), "identity": identity}
