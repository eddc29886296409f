"""Head-pose samplers: sample ``i`` of a data set is a pure function of ``(seed, i)``.

Angles follow :mod:`stereohead.pose` (degrees, relative to the left camera).

Samplers
--------
``random``
    Independent uniform angles, ``rng = default_rng([seed, i, TAG])``;
    ``sequence_id = i``, ``frame = 0``.
``grid``
    ``i`` enumerates the full pan x tilt x roll grid (``grid_steps`` points per
    angle, ends included, pan slowest, roll fastest); past the grid size it
    cycles: ``sequence_id`` = cycle number, ``frame`` = grid position.
``sequence``
    ``sequence_id = i // L``, ``frame = i % L`` (``L = sequence_length``): a
    person looking around freely, filmed at :data:`FPS` frames per second. The
    trajectory of a sequence is drawn from ``default_rng([seed, sequence_id,
    TAG])`` as *fixations* (gaze targets uniform over the ranges, held for
    0.4-2.5 s) joined by *saccade-like head turns* with a minimum-jerk velocity
    profile and peak angular speed 60-140 deg/s (head turns of people looking
    around peak at roughly 100-300 deg/s only for fast orienting; 150 deg/s is a
    generous cap for relaxed looking), plus a slow sinusoidal drift of a few
    degrees (breathing, postural sway). Evaluating a frame draws the sequence's
    few dozen segment parameters and locates the frame among them: the cost does
    not grow with the frame index or depend on earlier calls.

``glances``
    As ``sequence``, but a person at a desk or a wheel: :data:`AHEAD_SHARE` of the
    fixations rest on what is straight ahead (the screen or the road: pan and roll about
    0, tilt a little down, spread by :data:`AHEAD_SPREAD_DEG`), the others are glances
    anywhere in the ranges (a mirror, the keyboard, a passenger, a side window).

``natural``
    As ``sequence``, but the fixation targets are where the person *looks*, and the head
    turns only part of the way there, the eyes doing the rest, as people's heads do:
    :data:`HEAD_SHARE_PAN` of the gaze's azimuth, :data:`HEAD_SHARE_UP` of its elevation
    above the horizon and :data:`HEAD_SHARE_DOWN` below it (Kim, Reed and Martin, "A model
    of head movement contribution for gaze transitions", Ergonomics 53(4), 447-457, 2010,
    doi:10.1080/00140130903483713: bootstrap regressions over targets on horizontal and
    vertical arcs; their model has no roll, so roll targets are as ``sequence``'s). The gaze
    targets are uniform over the ranges, so over the default pan range the head stays
    within about +-62 deg and its mean absolute pan is about two thirds of ``sequence``'s;
    the eyes' share then stays within their own reach (about 35 deg either side). The
    turns' speeds and the holds are ``sequence``'s.

Default ranges: pan +-90 deg (the papers' range), tilt +-40 deg (a natural range
for looking up and down without strain: voluntary neck flexion/extension reach
~50-60 deg, everyday looking stays well inside +-40 deg) and roll +-20 deg.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from stereohead.errors import UserError
from stereohead.pose import ANGLES, Pose

SAMPLERS = ("random", "grid", "sequence", "glances", "natural")
#: Samplers whose samples are frames of sequences (one person, room and light per sequence).
SEQUENCE_SAMPLERS = ("sequence", "glances", "natural")
#: Frame rate assumed by the ``sequence`` sampler (the cameras ran at 15-30 fps).
FPS = 25.0
#: Peak angular speed of head turns, deg/s (bounds).
TURN_SPEED_DEG_S = (60.0, 140.0)
#: Fixation durations, s.
FIXATION_S = (0.4, 2.5)
#: Shortest head turn, s.
MIN_TURN_S = 0.25
#: Drift: per-angle amplitude as a fraction of the range width (capped in degrees) and frequency band.
DRIFT_FRACTION, DRIFT_MAX_DEG, DRIFT_HZ = 0.04, 4.0, (0.05, 0.3)
DEFAULT_GRID_STEPS = (19, 9, 5)          # 10 deg steps over the default ranges
#: ``glances``: share of fixations on what is ahead, where "ahead" is (pan, tilt, roll) and its spread, deg.
AHEAD_SHARE = 0.6
AHEAD_DEG = (0.0, -5.0, 0.0)
AHEAD_SPREAD_DEG = (6.0, 5.0, 3.0)
#: ``natural``: share of a gaze shift the head makes, horizontally and above and below the horizon
#: (Kim, Reed and Martin 2010; see the module docstring).
HEAD_SHARE_PAN, HEAD_SHARE_UP, HEAD_SHARE_DOWN = 0.69, 0.52, 0.08

_TAG = {"random": 0x52414E44, "sequence": 0x53455131}
_DOMAIN = {"pan": (-180.0, 180.0), "tilt": (-90.0, 90.0), "roll": (-180.0, 180.0)}


@dataclass(frozen=True)
class PoseRanges:
    """Closed intervals (degrees) of the sampled pan, tilt and roll."""

    pan: tuple[float, float] = (-90.0, 90.0)
    tilt: tuple[float, float] = (-40.0, 40.0)
    roll: tuple[float, float] = (-20.0, 20.0)

    def __post_init__(self) -> None:
        for name in ANGLES:
            value = getattr(self, name)
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise UserError(f"PoseRanges.{name} must be a (low, high) pair of degrees, got {value!r}") from None
            dlo, dhi = _DOMAIN[name]
            if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
                raise UserError(f"PoseRanges.{name}=({lo}, {hi}): need finite low < high")
            if lo < dlo or hi > dhi:
                raise UserError(f"PoseRanges.{name}=({lo}, {hi}) leaves the convention's domain [{dlo}, {dhi}] deg")
            object.__setattr__(self, name, (lo, hi))

    def as_array(self) -> np.ndarray:
        """(3, 2) array of [low, high] rows for pan, tilt, roll."""
        return np.array([self.pan, self.tilt, self.roll], dtype=np.float64)


def _random(i: int, seed: int, ranges: PoseRanges) -> np.ndarray:
    rng = np.random.default_rng([seed, i, _TAG["random"]])
    r = ranges.as_array()
    return rng.uniform(r[:, 0], r[:, 1])


def _grid(i: int, ranges: PoseRanges, steps: Sequence[int]) -> tuple[np.ndarray, int, int]:
    steps = tuple(int(s) for s in steps)
    if len(steps) != 3 or min(steps) < 1:
        raise UserError(f"grid_steps must be three positive integers (pan, tilt, roll), got {steps}")
    n = int(np.prod(steps))
    cycle, pos = divmod(i, n)
    idx = np.unravel_index(pos, steps)
    r = ranges.as_array()
    vals = [(lo + hi) / 2 if s == 1 else lo + (hi - lo) * k / (s - 1) for (lo, hi), s, k in zip(r, steps, idx)]
    return np.array(vals), cycle, pos


@lru_cache(maxsize=256)
def _sequence_params(seed: int, sequence_id: int, ranges: PoseRanges, length: int, fps: float,
                     style: str = "sequence"):
    """All random parameters of one sequence (pure; cached only for speed)."""
    rng = np.random.default_rng([seed, sequence_id, _TAG["sequence"]])
    r = ranges.as_array()
    width = r[:, 1] - r[:, 0]
    amp = np.minimum(DRIFT_FRACTION * width, DRIFT_MAX_DEG)
    # Fixation targets stay inside the ranges shrunk by the drift, so the sum rarely needs clipping.
    lo, hi = r[:, 0] + amp, r[:, 1] - amp
    duration = length / fps
    n_seg = int(np.ceil((duration + FIXATION_S[1]) / (FIXATION_S[0] + MIN_TURN_S))) + 2
    targets = rng.uniform(lo, hi, (n_seg + 1, 3))
    hold = rng.uniform(*FIXATION_S, n_seg)
    speed = rng.uniform(*TURN_SPEED_DEG_S, n_seg)
    # Minimum-jerk turn of amplitude A over T has peak speed 1.875 A / T.
    amplitude = np.linalg.norm(np.diff(targets, axis=0), axis=1)
    turn = np.maximum(MIN_TURN_S, 1.875 * amplitude / speed)
    # Segment k: hold targets[k] for hold[k], then turn to targets[k+1] over turn[k].
    # Start at a random phase of the first fixation so frame 0 is not always a fixation onset.
    start = np.concatenate([[0.0], np.cumsum(hold + turn)[:-1]]) - rng.uniform(0.0, hold[0])
    freq = rng.uniform(*DRIFT_HZ, (2, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (2, 3))
    if style == "glances":  # drawn after the rest, so a sequence's timing is the same under both samplers
        ahead = rng.uniform(size=len(targets)) < AHEAD_SHARE
        near = rng.normal(AHEAD_DEG, AHEAD_SPREAD_DEG, (len(targets), 3))
        targets = np.where(ahead[:, None], np.clip(near, lo, hi), targets)
    elif style == "natural":  # the targets are the gaze's; the head makes its share of each
        targets[:, 0] *= HEAD_SHARE_PAN
        targets[:, 1] *= np.where(targets[:, 1] > 0, HEAD_SHARE_UP, HEAD_SHARE_DOWN)
    if style != "sequence":
        amplitude = np.linalg.norm(np.diff(targets, axis=0), axis=1)
        turn = np.maximum(MIN_TURN_S, 1.875 * amplitude / speed)
        offset = -start[0]
        start = np.concatenate([[0.0], np.cumsum(hold + turn)[:-1]]) - offset
    return targets, hold, turn, start, amp, freq, phase


def _sequence(frame: int, seed: int, sequence_id: int, ranges: PoseRanges, length: int, fps: float,
              style: str = "sequence") -> np.ndarray:
    targets, hold, turn, start, amp, freq, phase = _sequence_params(seed, sequence_id, ranges, length, fps, style)
    t = frame / fps
    k = int(np.clip(np.searchsorted(start, t, side="right") - 1, 0, len(hold) - 1))
    tau = (t - start[k] - hold[k]) / turn[k]
    if tau <= 0.0:
        base = targets[k]
    else:
        s = min(tau, 1.0)
        blend = s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)      # minimum-jerk position profile
        base = targets[k] + blend * (targets[k + 1] - targets[k])
    drift = amp * 0.5 * (np.sin(2 * np.pi * freq[0] * t + phase[0]) + np.sin(2 * np.pi * freq[1] * t + phase[1]))
    r = ranges.as_array()
    return np.clip(base + drift, r[:, 0], r[:, 1])


def pose_for_index(sampler: str, i: int, seed: int, ranges: PoseRanges = PoseRanges(), *,
                   grid_steps: Sequence[int] = DEFAULT_GRID_STEPS, sequence_length: int = 300,
                   fps: float = FPS) -> tuple[Pose, int, int]:
    """The head pose of sample ``i``.

    Parameters
    ----------
    sampler : {'random', 'grid', 'sequence', 'glances', 'natural'}
    i : int
        Sample index, >= 0.
    seed : int
        Data-set seed, >= 0.
    ranges : PoseRanges
    grid_steps : (3,) ints
        Grid points per angle (pan, tilt, roll) for ``grid``.
    sequence_length : int
        Frames per sequence for the sequence samplers (:data:`SEQUENCE_SAMPLERS`).
    fps : float
        Frame rate for the sequence samplers.

    Returns
    -------
    pose : Pose
    sequence_id, frame : int
        See the module docstring.
    """
    i, seed = int(i), int(seed)
    if i < 0 or seed < 0:
        raise ValueError(f"sample index and seed must be non-negative, got i={i}, seed={seed}")
    if sampler == "random":
        a, seq, frame = _random(i, seed, ranges), i, 0
    elif sampler == "grid":
        a, seq, frame = _grid(i, ranges, grid_steps)
    elif sampler in SEQUENCE_SAMPLERS:
        if sequence_length < 1 or not fps > 0:
            raise UserError(f"sequence_length ({sequence_length}) and fps ({fps}) must be positive")
        seq, frame = divmod(i, int(sequence_length))
        a = _sequence(frame, seed, seq, ranges, int(sequence_length), float(fps), sampler)
    else:
        raise UserError(f"unknown pose sampler {sampler!r}; expected one of {SAMPLERS}")
    return Pose(float(a[0]), float(a[1]), float(a[2])), int(seq), int(frame)
