"""Running the estimator over a frame source into a pose CSV or JSON lines (and an annotated video, a live view).

Each row is written and flushed as its frame is done, so an interrupted run
(Ctrl-C) or a source that fails part-way leaves a valid CSV of every frame done
so far, and the video closed up to the same frame.

``out="-"`` (or a ``.jsonl`` file) streams JSON lines instead of CSV, one object
per frame: ``{"frame": 0, "timestamp": 0.0, "found": true, "predicted": false,
"pan": 12.3, ..., "ms": 14.2}``, the CSV's fields as numbers, booleans or null
(see :func:`json_row`), for other programs (a ROS node) to read from a pipe.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from pathlib import Path

import cv2
from tqdm.auto import tqdm

from stereohead.errors import UserError
from stereohead.live.draw import annotate
from stereohead.live.sources import FrameSource
from stereohead.runtime.estimator import CSV_COLUMNS, Estimator

__all__ = ["PoseCsvWriter", "PoseJsonWriter", "AnnotatedVideo", "pose_writer", "json_row", "run_estimator"]


class _RowWriter:
    """One row per frame to ``path`` (``-``: standard output), flushed as it is written."""

    def __init__(self, path: str | os.PathLike):
        self.path = str(path)
        if self.path == "-":
            self._file = sys.stdout
        else:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w", newline="")
        self.rows = 0

    def _write(self, frame: int, result, timestamp: float | None) -> None:
        raise NotImplementedError

    def write(self, frame: int, result, timestamp: float | None = None) -> None:
        self._write(frame, result, timestamp)
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        if self._file is not sys.stdout:
            self._file.close()


class PoseCsvWriter(_RowWriter):
    """Writes :data:`~stereohead.runtime.estimator.CSV_COLUMNS` rows to ``path``, flushed per row.

    ``path`` ``-`` writes to standard output.
    """

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        self._writer = csv.DictWriter(self._file, fieldnames=CSV_COLUMNS)
        self._writer.writeheader()
        self._file.flush()

    def _write(self, frame: int, result, timestamp: float | None) -> None:
        self._writer.writerow(result.row(frame))


_INTEGER_FIELDS = {"frame", "x0", "y0", "x1", "y1"}
_BOOLEAN_FIELDS = {"found", "predicted"}


def json_row(frame: int, result, timestamp: float | None) -> dict:
    """One frame as a JSON-ready object: ``frame``, ``timestamp`` (seconds), then the CSV's fields.

    The values are those of the CSV row (same rounding): integers for ``frame``
    and the box, booleans for ``found``/``predicted``, floats otherwise, and None
    (JSON null) where the CSV field is empty.
    """
    row = result.row(frame)
    out: dict = {"frame": int(frame), "timestamp": None if timestamp is None else round(float(timestamp), 6)}
    for key in CSV_COLUMNS[1:]:
        value = row[key]
        if value == "":
            out[key] = None
        elif key in _BOOLEAN_FIELDS:
            out[key] = value == "1"
        elif key in _INTEGER_FIELDS:
            out[key] = int(value)
        else:
            out[key] = float(value)
    return out


class PoseJsonWriter(_RowWriter):
    """JSON lines (one object per frame, :func:`json_row`) to ``path`` (``-``: standard output), flushed per line."""

    def _write(self, frame: int, result, timestamp: float | None) -> None:
        self._file.write(json.dumps(json_row(frame, result, timestamp), allow_nan=False) + "\n")


def pose_writer(out: str | os.PathLike):
    """The writer ``out`` asks for: JSON lines for ``-`` and ``.jsonl``/``.ndjson`` files, CSV otherwise."""
    if str(out) == "-" or Path(str(out)).suffix.lower() in (".jsonl", ".ndjson"):
        return PoseJsonWriter(out)
    return PoseCsvWriter(out)


class AnnotatedVideo:
    """An MP4 (OpenCV's ``mp4v``) of annotated left images; opened at the first frame's size."""

    def __init__(self, path: str | os.PathLike, fps: float = 25.0):
        self.path, self.fps = Path(path), float(fps)
        if self.path.suffix.lower() not in (".mp4", ".avi", ".mov"):
            raise UserError(f"--video {self.path}: give an .mp4 (or .avi, .mov) file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = None
        self.frames = 0

    def write(self, image_bgr) -> None:
        """Append one BGR frame; the first one opens the file at its size (ValueError if OpenCV cannot)."""
        if self._writer is None:
            h, w = image_bgr.shape[:2]
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._writer.isOpened():
                raise UserError(f"cannot write the video {self.path} (OpenCV has no mp4v encoder here)")
        self._writer.write(image_bgr)
        self.frames += 1

    def close(self) -> None:
        """Finish the file (nothing to do if no frame was written)."""
        if self._writer is not None:
            self._writer.release()


def _total(source) -> int | None:
    total = getattr(source, "total", None)
    if callable(total):
        return total()
    return len(source)


def run_estimator(estimator: Estimator, source: FrameSource, out: str | os.PathLike, *,
                  video: str | os.PathLike | None = None, fps: float = 25.0, progress: bool = True,
                  view=None, max_frames: int | None = None) -> dict:
    """Estimate every frame of ``source`` in order, one output row each (:func:`pose_writer`).

    The estimator is reset whenever the source's sequence id changes. ``view``
    (e.g. :class:`~stereohead.live.view.RerunView`) gets every frame's result;
    ``max_frames`` stops after that many frames. Frames without a timestamp of
    their own are stamped ``index / fps``.

    Returns ``frames`` (rows written), ``found``, ``dropped`` (frames a live
    source skipped while the estimator was busy), ``seconds``, ``interrupted``
    (Ctrl-C, or the reader of standard output went away) and ``error`` (the
    message of a frame that could not be read or processed, or None). Rows
    already written stay valid in every case.
    """
    movie = AnnotatedVideo(video, fps) if video else None
    writer = pose_writer(out)
    stats = {"frames": 0, "found": 0, "dropped": 0, "seconds": 0.0, "interrupted": False, "error": None}
    total = _total(source)
    if max_frames is not None:
        total = max_frames if total is None else min(total, max_frames)
    bar = tqdm(total=total, desc="estimate", unit="frame", disable=not progress, dynamic_ncols=True,
               file=sys.stderr)
    t0 = time.perf_counter()
    shown = t0 - 1.0  # the first frame shows the figures at once
    sequence = object()
    try:
        for frame in source:
            if frame.sequence != sequence:
                estimator.reset()
                sequence = frame.sequence
            try:
                result = estimator.process(frame.left, frame.right)
            except UserError as exc:  # a frame the rig does not fit: named, and the run ends as a fault
                raise UserError(f"frame {frame.index} ({frame.name}): {exc}") from None
            stamp = frame.timestamp if frame.timestamp is not None else frame.index / fps
            writer.write(frame.index, result, stamp)
            if movie is not None:
                movie.write(annotate(frame.left, result, estimator.rig))
            if view is not None:
                view.log(frame, result, stamp)
            stats["frames"] += 1
            stats["found"] += int(result.found)
            stats["dropped"] = getattr(source, "dropped", 0)
            now = time.perf_counter()
            if now - shown > 0.5 or stats["frames"] == total:  # the line's own figures, twice a second
                bar.set_postfix_str(f"{stats['frames'] / max(now - t0, 1e-9):.1f} frames/s, "
                                    f"{stats['dropped']} dropped", refresh=False)
                shown = now
            bar.update(1)
            if max_frames is not None and stats["frames"] >= max_frames:
                break
    except KeyboardInterrupt:
        stats["interrupted"] = True
    except BrokenPipeError:
        # the program reading our standard output has gone: stop like Ctrl-C, and keep Python's
        # exit-time flush of stdout from failing on the closed pipe
        stats["interrupted"] = True
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except UserError as exc:  # a source that fails (a camera gone, a truncated file): the rows so far stay
        stats["error"] = str(exc)
    finally:
        bar.close()
        close = getattr(source, "close", None)
        if callable(close):
            close()
        stats["dropped"] = getattr(source, "dropped", 0)
        writer.close()
        if movie is not None:
            movie.close()
        if view is not None:
            view.close()
        stats["seconds"] = time.perf_counter() - t0
    return stats
