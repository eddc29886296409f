"""Where stereo frames come from: a rendered dataset folder, or image pairs on disk.

A source is a sized iterable of :class:`Frame`; the estimator's command runs
over any of them the same way. Images are RGB uint8, ``(rows, columns, 3)``.
"""

from __future__ import annotations

import glob as globlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from stereohead.errors import InputNotFoundError, UserError
from stereohead.rig import StereoRig

__all__ = ["Frame", "FrameSource", "DatasetFrames", "ImagePairFrames", "read_image"]


@dataclass(frozen=True)
class Frame:
    """One stereo pair.

    Attributes
    ----------
    index : int
        Position in the source, from 0.
    left, right : (H, W, 3) uint8
        Rectified RGB images.
    sequence : int or None
        Sequence the frame belongs to; the estimator starts afresh when it changes
        (None: one sequence throughout).
    name : str
        Where the frame came from (file names, dataset index), for messages.
    timestamp : float or None
        Seconds: capture time (Unix time) for a camera, position in the file for a video;
        None where the source has no clock (the run then counts ``index / fps``).
    """

    index: int
    left: np.ndarray
    right: np.ndarray
    sequence: int | None = None
    name: str = ""
    timestamp: float | None = None


class FrameSource:
    """An iterable of :class:`Frame` with the rig its pairs come from (None: unknown).

    ``dropped`` counts frames a live source delivered but skipped because the
    estimator was still busy (always 0 for files); ``fps`` is the source's own
    frame rate where it has one.
    """

    rig: StereoRig | None = None
    dropped: int = 0
    fps: float | None = None

    def __len__(self) -> int:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        raise NotImplementedError

    def total(self) -> int | None:
        """How many frames to expect (None: a live stream, no end known)."""
        return len(self)

    def close(self) -> None:
        """Release devices and files (nothing to do for folders of images)."""


class DatasetFrames(FrameSource):
    """The pairs of a rendered dataset folder, in order, with its rig and sequences.

    Only the images are passed on: the estimator never sees the labels.
    """

    def __init__(self, path: str | os.PathLike):
        from stereohead.data.renders import open_dataset

        path = Path(path)
        if not path.exists():
            raise InputNotFoundError(f"no dataset folder {path}")
        self.path = path
        self.dataset = open_dataset(path)
        self.dataset.require_full_frames("the estimator")
        self.rig = self.dataset.rig

    def __len__(self) -> int:
        return len(self.dataset)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self.dataset)):
            s = self.dataset[i]
            yield Frame(i, s.left, s.right, s.sequence, f"{self.path.name}[{i}]")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """An image file as RGB uint8; ValueError naming the file when it cannot be read."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise UserError(f"{path} is not a readable image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _expand(pattern: str, side: str) -> list[str]:
    files = sorted(globlib.glob(os.path.expanduser(pattern)))
    if not files:
        raise InputNotFoundError(f"--{side} {pattern!r} matches no file")
    return files


class ImagePairFrames(FrameSource):
    """Left and right image files matched by two glob patterns, paired in sorted order.

    Raises
    ------
    FileNotFoundError
        A pattern that matches nothing.
    ValueError
        Different numbers of left and right images.
    """

    def __init__(self, left_glob: str, right_glob: str, rig: StereoRig | None = None):
        self.left_files, self.right_files = _expand(left_glob, "left"), _expand(right_glob, "right")
        if len(self.left_files) != len(self.right_files):
            raise UserError(f"{len(self.left_files)} left images but {len(self.right_files)} right images "
                             f"({left_glob!r}, {right_glob!r}); every left image needs its right one")
        self.rig = rig

    def __len__(self) -> int:
        return len(self.left_files)

    def __iter__(self) -> Iterator[Frame]:
        for i, (lf, rf) in enumerate(zip(self.left_files, self.right_files)):
            left, right = read_image(lf), read_image(rf)
            if left.shape != right.shape:
                raise UserError(f"pair {i}: {Path(lf).name} is {left.shape[1]}x{left.shape[0]} but "
                                 f"{Path(rf).name} is {right.shape[1]}x{right.shape[0]}")
            yield Frame(i, left, right, None, f"{Path(lf).name} / {Path(rf).name}")
