"""Running the estimator over a frame source into a pose CSV (and an annotated video).

Each row is written and flushed as its frame is done, so an interrupted run
(Ctrl-C) or a source that fails part-way leaves a valid CSV of every frame done
so far, and the video closed up to the same frame.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from pathlib import Path

import cv2
from tqdm.auto import tqdm

from .draw import annotate
from .estimator import CSV_COLUMNS, Estimator
from .sources import FrameSource

__all__ = ["PoseCsvWriter", "AnnotatedVideo", "run_estimator"]


class PoseCsvWriter:
    """Writes :data:`~stereohead.estimator.CSV_COLUMNS` rows to ``path`` (``-``: standard output), flushed per row."""

    def __init__(self, path: str | os.PathLike):
        self.path = str(path)
        if self.path == "-":
            self._file = sys.stdout
        else:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=CSV_COLUMNS)
        self._writer.writeheader()
        self._file.flush()
        self.rows = 0

    def write(self, frame: int, result) -> None:
        self._writer.writerow(result.row(frame))
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        if self._file is not sys.stdout:
            self._file.close()


class AnnotatedVideo:
    """An MP4 (OpenCV's ``mp4v``) of annotated left images; opened at the first frame's size."""

    def __init__(self, path: str | os.PathLike, fps: float = 25.0):
        self.path, self.fps = Path(path), float(fps)
        if self.path.suffix.lower() not in (".mp4", ".avi", ".mov"):
            raise ValueError(f"--video {self.path}: give an .mp4 (or .avi, .mov) file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = None
        self.frames = 0

    def write(self, image_bgr) -> None:
        if self._writer is None:
            h, w = image_bgr.shape[:2]
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._writer.isOpened():
                raise ValueError(f"cannot write the video {self.path} (OpenCV has no mp4v encoder here)")
        self._writer.write(image_bgr)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()


def run_estimator(estimator: Estimator, source: FrameSource, out: str | os.PathLike, *,
                  video: str | os.PathLike | None = None, fps: float = 25.0, progress: bool = True) -> dict:
    """Estimate every frame of ``source`` in order, one CSV row each.

    The estimator is reset whenever the source's sequence id changes. Returns
    ``frames`` (rows written), ``found``, ``seconds``, ``interrupted`` (Ctrl-C)
    and ``error`` (the message of a frame that could not be read or processed,
    or None). Rows already written stay valid in every case.
    """
    writer = PoseCsvWriter(out)
    movie = AnnotatedVideo(video, fps) if video else None
    stats = {"frames": 0, "found": 0, "seconds": 0.0, "interrupted": False, "error": None}
    bar = tqdm(total=len(source), desc="estimate", unit="frame", disable=not progress, dynamic_ncols=True,
               file=sys.stderr)
    t0 = time.perf_counter()
    sequence = object()
    try:
        for frame in source:
            if frame.sequence != sequence:
                estimator.reset()
                sequence = frame.sequence
            try:
                result = estimator.process(frame.left, frame.right)
            except ValueError as exc:
                raise ValueError(f"frame {frame.index} ({frame.name}): {exc}") from None
            writer.write(frame.index, result)
            if movie is not None:
                movie.write(annotate(frame.left, result, estimator.rig))
            stats["frames"] += 1
            stats["found"] += int(result.found)
            bar.update(1)
    except KeyboardInterrupt:
        stats["interrupted"] = True
    except ValueError as exc:
        stats["error"] = str(exc)
    finally:
        bar.close()
        writer.close()
        if movie is not None:
            movie.close()
        stats["seconds"] = time.perf_counter() - t0
    return stats
