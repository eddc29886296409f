"""Fusion of the depth channel over the frames of a sequence (robot side).

The estimator sees video: the head moves little from one frame to the next, while
the stereo noise of each frame is new. The pattern (:mod:`stereohead.patterns`) already
aligns the head: its box follows the head in the image and its depth is relative to the
nose. :class:`PatternFusion` averages the depth channel of the last ``window`` patterns
cell by cell, so the stereo noise falls by up to ``sqrt(window)`` on a still head; values
farther than ``reject_m`` from the cell's median over the window (a frame whose anchor or
match went wrong, or a head that turned) are left out of the mean. The head cells and
the gray channel are those of the current frame, so the contour never lags.

Call :meth:`PatternFusion.update` once per frame with the frame's pattern and
:meth:`PatternFusion.reset` when a new sequence or person starts (or the head was lost).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from stereohead.frontend.pattern import HEAD_DEPTH_RANGE_M, PATTERN_HEIGHT, PATTERN_WIDTH

__all__ = ["PatternFusion"]


class PatternFusion:
    """Running robust mean of the depth channel of a sequence's patterns.

    Parameters
    ----------
    window : int
        Frames averaged (the current one and ``window - 1`` before it); 1 passes
        patterns through unchanged.
    reject_m : float
        A cell's value in a past frame counts only if it lies within this depth
        (metres) of the cell's median over the window.
    depth_channel : int
        Index of the depth channel in a ``(C, 32, 24)`` pattern (0 for the kinds
        ``depth`` and ``depth+gray``).
    """

    def __init__(self, window: int = 5, reject_m: float = 0.02, depth_channel: int = 0):
        if not isinstance(window, (int, np.integer)) or isinstance(window, bool) or window < 1:
            raise ValueError(f"window must be an int >= 1, not {window!r}")
        if not (isinstance(reject_m, (int, float)) and np.isfinite(reject_m) and reject_m > 0):
            raise ValueError(f"reject_m must be a positive number of metres, not {reject_m!r}")
        self.window = int(window)
        self.reject = float(reject_m) / HEAD_DEPTH_RANGE_M  # in channel units
        self.depth_channel = int(depth_channel)
        self._history: deque[np.ndarray] = deque(maxlen=self.window)

    def reset(self) -> None:
        """Forget the frames seen so far (a new sequence, person, or a lost head)."""
        self._history.clear()

    def __len__(self) -> int:
        """Frames currently in the window."""
        return len(self._history)

    def update(self, pattern: np.ndarray) -> np.ndarray:
        """Add one frame's pattern and return its fused copy.

        Parameters
        ----------
        pattern : (32, 24) or (C, 32, 24) float32
            The frame's depth channel, or the whole pattern (then only
            ``depth_channel`` is fused). 0 marks background.

        Returns
        -------
        ndarray
            Same shape and dtype; head cells of the depth channel hold the robust mean
            over the window, everything else is the frame's own.
        """
        pattern = np.asarray(pattern)
        if pattern.shape[-2:] != (PATTERN_HEIGHT, PATTERN_WIDTH) or pattern.ndim not in (2, 3):
            raise ValueError(f"pattern must be ({PATTERN_HEIGHT}, {PATTERN_WIDTH}) or "
                             f"(C, {PATTERN_HEIGHT}, {PATTERN_WIDTH}), got {pattern.shape}")
        depth = pattern if pattern.ndim == 2 else pattern[self.depth_channel]
        self._history.append(depth.astype(np.float64))
        out = pattern.astype(np.float32, copy=True)
        if len(self._history) == 1:
            return out
        head = depth > 0
        stack = np.stack(self._history)[:, head]  # (frames, head cells of this frame)
        present = stack > 0  # the current frame is present in every column: no empty median
        median = np.nanmedian(np.where(present, stack, np.nan), axis=0)
        keep = present & (np.abs(stack - median) <= self.reject)
        kept = keep.sum(axis=0)
        # Two frames far apart have no majority: the current one stands.
        fused = np.where(kept > 0, np.where(keep, stack, 0.0).sum(axis=0) / np.maximum(kept, 1), stack[-1])
        target = out if out.ndim == 2 else out[self.depth_channel]
        target[head] = fused.astype(np.float32)
        return out
