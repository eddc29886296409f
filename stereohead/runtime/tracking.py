"""Smoothing head angles over time: a constant-velocity Kalman filter (OpenCV's).

The first paper runs a Kalman filter over the networks' angles in its robot
scenario (9.7 -> 9.1 deg pan error for new users). :class:`PoseFilter` does that
with :class:`cv2.KalmanFilter` (kept and tested by OpenCV, already a dependency):
per angle a position and a velocity, white-noise acceleration between frames.

* A frame with a measurement: predict, then correct with it.
* A frame without one (no head found): predict only, flagged ``predicted``, for at
  most ``max_predicted`` frames in a row; after that the track is dropped and the
  next measurement starts a new one (no stale velocity carries into a new person).

The noise levels are in degrees and seconds, so one tuning serves any frame rate;
their defaults were chosen on rendered sequences of *training* identities
(``benchmarks/kalman_tuning.py``), never on test people.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stereohead.errors import UserError

__all__ = ["PoseFilter", "FilterSettings", "FilterOutput"]


@dataclass(frozen=True)
class FilterSettings:
    """Tuning of :class:`PoseFilter`.

    Attributes
    ----------
    acceleration : float or (pan, tilt, roll)
        Standard deviation of the head's angular acceleration, deg/s^2 (white-noise
        acceleration model: larger follows fast turns sooner, smooths less); one value
        for every angle, or one per angle (a pan-only filter takes the first).
    measurement : float or (pan, tilt, roll)
        Standard deviation of one frame's angle measurement, degrees (the
        network's error on a frame); one value, or one per angle.
    fps : float
        Frame rate of the sequence: the time step is ``1 / fps``.
    max_predicted : int
        Frames without a measurement that are bridged by prediction before the
        track is dropped.
    initial_velocity : float
        Standard deviation of the unknown velocity when a track starts, deg/s.
    """

    # per angle (pan, tilt, roll), chosen on sequences of training people (benchmarks/kalman_tuning.py):
    # tilt, which the nets measure well and heads change fast, is barely smoothed
    acceleration: float | tuple[float, float, float] = (800.0, 1600.0, 1600.0)
    measurement: float | tuple[float, float, float] = (30.0, 2.0, 30.0)
    fps: float = 25.0
    max_predicted: int = 5
    initial_velocity: float = 60.0

    def __post_init__(self) -> None:
        for name in ("acceleration", "measurement"):
            value = getattr(self, name)
            values = np.atleast_1d(np.asarray(value, dtype=np.float64)) if not isinstance(value, str) else None
            if values is None or values.ndim != 1 or len(values) not in (1, 3) \
                    or not (np.all(np.isfinite(values)) and np.all(values > 0)):
                raise UserError(f"filter {name} must be a positive number or three (pan, tilt, roll), "
                                 f"got {value!r}")
            if len(values) == 3:
                object.__setattr__(self, name, tuple(float(v) for v in values))
        for name in ("fps", "initial_velocity"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise UserError(f"filter {name} must be a positive number, got {value!r}")
        if isinstance(self.max_predicted, bool) or not isinstance(self.max_predicted, int) or self.max_predicted < 0:
            raise UserError(f"filter max_predicted must be a whole number >= 0, got {self.max_predicted!r}")

    def per_angle(self, name: str, n: int) -> np.ndarray:
        """``acceleration`` or ``measurement`` for each of ``n`` filtered angles (pan first)."""
        values = np.atleast_1d(np.asarray(getattr(self, name), dtype=np.float64))
        return values[np.minimum(np.arange(n), len(values) - 1)]  # one value: every angle; beyond roll: roll's


@dataclass(frozen=True)
class FilterOutput:
    """The filter's answer for one frame.

    Attributes
    ----------
    angles : (n,) float64 or None
        Filtered angles in degrees; None when there is no track (nothing seen yet,
        or the head was lost for longer than ``max_predicted`` frames).
    predicted : bool
        The angles are a prediction through a frame without a measurement.
    """

    angles: np.ndarray | None
    predicted: bool


class PoseFilter:
    """Constant-velocity Kalman filter over ``n`` angles (pan, tilt, roll by default).

    Parameters
    ----------
    settings : FilterSettings
    n : int
        Number of angles filtered (1 for a pan-only estimate such as ``cog``).

    Examples
    --------
    >>> f = PoseFilter()
    >>> out = f.update(np.array([10.0, 0.0, 0.0]))   # a measurement
    >>> out = f.update(None)                          # a dropout: predicted
    >>> out.predicted
    True
    """

    def __init__(self, settings: FilterSettings = FilterSettings(), n: int = 3):
        if n < 1:
            raise ValueError(f"need at least one angle to filter, got n={n}")
        self.settings, self.n = settings, int(n)
        dt = 1.0 / settings.fps
        kf = cv2.KalmanFilter(2 * n, n, 0, cv2.CV_64F)
        transition = np.eye(2 * n)
        transition[:n, n:] = dt * np.eye(n)
        kf.transitionMatrix = transition
        kf.measurementMatrix = np.hstack([np.eye(n), np.zeros((n, n))])
        # Discrete white-noise acceleration: Q = q * [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] per angle.
        q = settings.per_angle("acceleration", n) ** 2
        block = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
        kf.processNoiseCov = np.kron(block, np.diag(q))
        self._measurement = settings.per_angle("measurement", n)
        kf.measurementNoiseCov = np.diag(self._measurement ** 2)
        self._kf = kf
        self._tracking = False
        self._missed = 0

    @property
    def tracking(self) -> bool:
        """A track is running (a measurement was seen within ``max_predicted`` frames)."""
        return self._tracking

    def reset(self) -> None:
        """Drop the track: the next measurement starts a new one (a new sequence or person)."""
        self._tracking = False
        self._missed = 0

    def _start(self, z: np.ndarray) -> None:
        n, s = self.n, self.settings
        self._kf.statePost = np.concatenate([z, np.zeros(n)]).reshape(-1, 1)
        self._kf.errorCovPost = np.diag(list(self._measurement ** 2) + [s.initial_velocity ** 2] * n)
        self._tracking = True
        self._missed = 0

    def update(self, measurement: np.ndarray | None) -> FilterOutput:
        """Advance one frame, with this frame's angles (degrees) or None when nothing was measured.

        A measurement with a NaN angle counts as none.
        """
        z = None
        if measurement is not None:
            z = np.asarray(measurement, dtype=np.float64).reshape(-1)
            if z.shape != (self.n,):
                raise ValueError(f"expected {self.n} angle(s), got shape {np.shape(measurement)}")
            if not np.isfinite(z).all():
                z = None
        if z is None:
            if not self._tracking:
                return FilterOutput(None, False)
            self._missed += 1
            if self._missed > self.settings.max_predicted:
                self.reset()
                return FilterOutput(None, False)
            state = self._kf.predict()
            # Without a correction OpenCV leaves statePost at the last corrected state; carry the
            # prediction forward so that the next frame predicts from here.
            self._kf.statePost = state.copy()
            self._kf.errorCovPost = self._kf.errorCovPre.copy()
            return FilterOutput(state[:self.n, 0].copy(), True)
        if not self._tracking:
            self._start(z)
            return FilterOutput(z.copy(), False)
        self._missed = 0
        self._kf.predict()
        state = self._kf.correct(z.reshape(-1, 1))
        return FilterOutput(state[:self.n, 0].copy(), False)
