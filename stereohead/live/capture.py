"""Live and recorded stereo input: cameras and video files through OpenCV's ``VideoCapture``.

Four layouts, one source class (:class:`CaptureFrames`):

* two cameras (``--camera 0,1``) or two video files (``--video-pair L.mp4 R.mp4``),
  one capture per camera;
* one camera (``--camera 0 --side-by-side``) or one video file
  (``--side-by-side-video V.mp4``) delivering both images side by side in one
  frame, reference (left) camera in the left half, as many USB stereo cameras do.

Frames are rectified with the rig file's :class:`~stereohead.camera.rigfile.StereoCalibration`,
or taken as they are (``calibration=None``: renders, cameras that rectify on board).

A camera is read on a thread of its own that keeps only the newest pair: when the
estimator is slower than the camera, the pairs it cannot take are dropped and
counted (:attr:`CaptureFrames.dropped`) rather than queued, so the answers stay
current and memory stays bounded. Files are read frame by frame, none dropped.

Faults end the stream with a ValueError naming the problem: a camera that stops
delivering, a file that ends before its own frame count (truncated, corrupt), two
files of different lengths, frames of another size than the rig's. The frames
before it have been delivered, so the outputs hold every good frame.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

import cv2
import numpy as np

from stereohead.errors import InputNotFoundError, UserError
from stereohead.live.sources import Frame, FrameSource
from stereohead.rig import StereoRig

__all__ = ["CaptureFrames", "live_rig", "camera_frames", "video_pair_frames", "side_by_side_video_frames",
           "parse_devices", "CAMERA_TIMEOUT_S"]

#: A camera that delivers nothing for this long is taken as gone.
CAMERA_TIMEOUT_S = 5.0


def parse_devices(spec: str) -> list[int | str]:
    """``"0,1"`` -> ``[0, 1]``; entries that are not numbers (``/dev/video2``, a URL, a file) stay strings."""
    parts = [p.strip() for p in str(spec).split(",")]
    if not parts or any(not p for p in parts) or len(parts) > 2:
        raise UserError(f"--camera {spec!r}: give one device (with --side-by-side) or two, e.g. 0,1")
    return [int(p) if p.isdigit() else p for p in parts]


def live_rig(rig_path: str | os.PathLike | None, rectified: bool):
    """The rig and calibration a camera or video run uses: ``(StereoRig, StereoCalibration or None)``.

    ``rig_path`` is a rig file; its calibration rectifies the frames, unless
    ``rectified`` (the frames come rectified: renders, on-board rectification). A
    rig file without raw calibration, or a dataset folder (renders), needs
    ``rectified``.
    """
    from stereohead.camera.rigfile import load_calibration, load_rig
    from stereohead.runtime.estimator import as_rig

    if rig_path is None:
        raise UserError("camera and video input needs --rig RIG: a rig file from `stereohead calibrate` or "
                         "`stereohead rig convert` (with --rectified also a dataset folder whose rig to use)")
    path = Path(rig_path)
    if path.is_dir():
        if not rectified:
            raise UserError(f"--rig {path} is a dataset folder, whose rig describes rectified renders: add "
                             "--rectified, or give a rig file with a calibration")
        return as_rig(path), None
    rig, calibration = load_rig(path), load_calibration(path)
    if rectified:
        return rig, None
    if calibration is None:
        raise UserError(f"rig file {path} holds no raw calibration, so it cannot rectify the frames: pass "
                         "--rectified if they come rectified (renders, on-board rectification), or calibrate "
                         "with `stereohead calibrate`")
    return rig, calibration


def _open_video(path: str | os.PathLike) -> cv2.VideoCapture:
    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"no video file {path}")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise UserError(f"cannot read the video {path}: not a format OpenCV reads here, or truncated/corrupt")
    return cap


def _open_camera(device: int | str, size: tuple[int, int] | None,
                 opener: Callable = cv2.VideoCapture):
    cap = opener(device)
    if not cap.isOpened():
        raise UserError(f"cannot open camera {device!r} (not connected, in use, or no permission)")
    if size is not None and hasattr(cap, "set"):
        # ask for the rig's size; what the camera really delivers is checked per frame
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
    return cap


def _frame_count(cap) -> int | None:
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if hasattr(cap, "get") else 0
    return n if n > 0 else None


def _fps(cap) -> float | None:
    fps = float(cap.get(cv2.CAP_PROP_FPS)) if hasattr(cap, "get") else 0.0
    return fps if 0.0 < fps < 1000.0 else None


class _ReaderThread:
    """A daemon thread that runs ``self._run`` until :meth:`stop` (the life of both readers below)."""

    def _start(self, name: str) -> None:
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        raise NotImplementedError

    def stop(self) -> None:
        """Ask the thread to end and wait for it briefly (a blocked camera read may outlive the wait)."""
        self._stop = True
        self._thread.join(timeout=2.0)


class _Newest(_ReaderThread):
    """A reader thread that keeps only the newest item ``read()`` gives; older ones are dropped.

    Every item read is either taken or counted in ``dropped``; ``read()``
    returning None ends the stream, an exception ends it with that error (both
    after the last pending item has been taken).
    """

    def __init__(self, read: Callable, timeout_s: float, what: str):
        self._read, self._timeout, self._what = read, timeout_s, what
        self._cond = threading.Condition()
        self._item = None
        self._end: BaseException | bool = False
        self.delivered = self.dropped = 0
        self._start("stereohead-capture")

    def _run(self) -> None:
        while not self._stop:
            try:
                item = self._read()
            except Exception as exc:  # handed to the consumer, which raises it in its own thread
                item, end = None, exc
            else:
                end = item is None
            with self._cond:
                if end is not False:
                    self._end = end
                    self._cond.notify_all()
                    return
                if self._item is not None:
                    self.dropped += 1
                self._item = item
                self.delivered += 1
                self._cond.notify_all()

    def take(self):
        """The newest item (waits for one); None at the end; raises the reader's error."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._item is not None or self._end is not False, self._timeout):
                raise UserError(f"{self._what} delivered no frame for {self._timeout:g} s (disconnected?)")
            if self._item is not None:
                item, self._item = self._item, None
                return item
            if isinstance(self._end, BaseException):
                raise self._end
            return None


class _Ahead(_ReaderThread):
    """A reader thread that prepares the next few items while the estimator works on this one.

    For files: nothing is dropped; the bounded queue (``depth`` items) keeps memory
    fixed. OpenCV releases the GIL while it decodes and remaps, so on a machine
    with a core to spare this hides the decoding and rectification time.
    """

    def __init__(self, produce: Callable, depth: int = 2):
        self._produce, self._queue = produce, queue.Queue(maxsize=depth)
        self._start("stereohead-read-ahead")

    def _run(self) -> None:
        while not self._stop:
            try:
                item = self._produce()
            except Exception as exc:
                item = exc
            while not self._stop:
                try:
                    self._queue.put(item, timeout=0.1)
                    break
                except queue.Full:
                    continue
            if item is None or isinstance(item, Exception):
                return

    def take(self):
        item = self._queue.get()
        if isinstance(item, Exception):
            raise item
        return item


class CaptureFrames(FrameSource):
    """Stereo frames from one or two capture objects (``cv2.VideoCapture`` or anything with ``read()``).

    Parameters
    ----------
    captures : sequence of capture objects
        Two (left, right) or one (``side_by_side``). Each needs ``read() -> (ok, image)``
        and ``isOpened()``; ``get``/``release`` are used where present.
    names : sequence of str
        How messages name each capture (``camera 0``, ``L.mp4``).
    rig : StereoRig
        The rectified rig the estimator runs on.
    side_by_side : bool
        One capture whose frames hold the left image in their left half.
    calibration : StereoCalibration, optional
        Rectifies each raw pair; None takes the frames as already rectified.
    live : bool
        A camera: read on a thread, keep the newest pair, drop (and count) the rest,
        timestamps are capture times (Unix seconds). Otherwise a file: every frame
        in order, timestamps are positions in the file.
    timeout_s : float
        Live only: how long a camera may deliver nothing before it is taken as gone.
    read_ahead : bool
        Files only: decode and rectify the next frames on a second thread (default on).

    Raises
    ------
    ValueError
        A capture that is not open, or a side-by-side layout with two captures.
    """

    def __init__(self, captures: Sequence, names: Sequence[str], rig: StereoRig, *, side_by_side: bool = False,
                 calibration=None, live: bool = False, timeout_s: float = CAMERA_TIMEOUT_S, read_ahead: bool = True):
        captures, names = list(captures), list(names)
        if len(captures) != (1 if side_by_side else 2) or len(names) != len(captures):
            raise UserError("give one capture for side-by-side frames and two (left, right) otherwise")
        for cap, name in zip(captures, names):
            if not cap.isOpened():
                raise UserError(f"{name} is not open")
        self.captures, self.names, self.rig = captures, names, rig
        self.side_by_side, self.calibration, self.live, self.timeout_s = side_by_side, calibration, live, timeout_s
        self.read_ahead = read_ahead and not live
        w, h = calibration.image_size if calibration is not None else (rig.width, rig.height)
        self.image_size = (int(w), int(h))
        self.fps = None if live else _fps(captures[0])
        counts = [_frame_count(c) for c in captures] if not live else [None]
        self._counts = counts
        self._reader: _Newest | None = None
        self.dropped = 0
        self.read_frames = 0

    # -- size ---------------------------------------------------------------------------------
    def __len__(self) -> int:
        n = self.total()
        if n is None:
            raise TypeError("a camera stream has no length")
        return n

    def total(self) -> int | None:
        """Frames to expect: the smallest frame count the files report (None: live, or no count known)."""
        known = [c for c in self._counts if c is not None]
        return min(known) if known and not self.live else None

    @property
    def what(self) -> str:
        """The captures' names joined by " and ", for messages and frame names."""
        return " and ".join(self.names)

    # -- reading ------------------------------------------------------------------------------
    def _read_raw(self):
        """One raw pair ``(left_bgr, right_bgr, timestamp)``; None at a file's proper end."""
        n = self.read_frames
        results = [cap.read() for cap in self.captures]
        stamp = time.time() if self.live else (n / self.fps if self.fps else None)
        ok = [bool(r[0]) and r[1] is not None for r in results]
        if not all(ok):
            if self.live:
                gone = [name for name, good in zip(self.names, ok) if not good]
                raise UserError(f"{' and '.join(gone)} stopped delivering frames after {n} frame(s) "
                                 "(disconnected?)")
            if any(ok):
                ended = [name for name, good in zip(self.names, ok) if not good]
                going = [name for name, good in zip(self.names, ok) if good]
                raise UserError(f"{', '.join(ended)} ended after {n} frame(s) but {', '.join(going)} goes on: "
                                 "the two videos must hold the same frames")
            for name, count in zip(self.names, self._counts):
                if count is not None and n < count:
                    raise UserError(f"{name} ended after {n} of its {count} frames: the file is truncated "
                                     "or corrupt")
            return None
        self.read_frames += 1
        images = [r[1] for r in results]
        if self.side_by_side:
            return (*self._split(images[0], n), stamp)
        for name, image in zip(self.names, images):
            self._check_size(image, name, n)
        return images[0], images[1], stamp

    def _check_size(self, image: np.ndarray, name: str, n: int, factor: int = 1) -> None:
        w, h = self.image_size
        if image.ndim not in (2, 3) or image.shape[:2] != (h, factor * w):
            what = "the rig's calibration" if self.calibration is not None else "the rig"
            got = f"{image.shape[1]}x{image.shape[0]}" if image.ndim >= 2 else f"shape {image.shape}"
            need = f"{factor * w}x{h}" + (f" (two {w}x{h} images side by side)" if factor == 2 else "")
            raise UserError(f"{name} frame {n} is {got}, but {what} needs {need}")

    def _split(self, image: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        self._check_size(image, self.names[0], n, factor=2)
        w = self.image_size[0]
        return image[:, :w], image[:, w:]

    def _finish(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """BGR (or gray) raw images -> rectified RGB."""
        left, right = (cv2.cvtColor(im, cv2.COLOR_GRAY2RGB if im.ndim == 2 else cv2.COLOR_BGR2RGB)
                       for im in (left, right))
        if self.calibration is not None:
            # fixed-point maps: about twice as fast to apply as float maps, well under 0.1 px apart
            left, right = self.calibration.rectify(left, right, map_type=cv2.CV_16SC2)
        return left, right

    def _read_finished(self):
        """One rectified RGB pair ``(left, right, timestamp)``; None at a file's proper end."""
        item = self._read_raw()
        if item is None:
            return None
        return (*self._finish(item[0], item[1]), item[2])

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        if self.live:
            # a camera: raw pairs on the reader thread, only the pair taken is converted and rectified
            self._reader = _Newest(self._read_raw, self.timeout_s, self.what)
        elif self.read_ahead:
            self._reader = _Ahead(self._read_finished)
        try:
            while True:
                if self._reader is None:
                    item = self._read_finished()
                else:
                    item = self._reader.take()
                    if self.live:
                        self.dropped = self._reader.dropped
                if item is None:
                    return
                left, right, stamp = item
                if self.live:
                    left, right = self._finish(left, right)
                yield Frame(index, left, right, None, f"{self.what} #{index}", stamp)
                index += 1
        finally:
            if self._reader is not None:
                self._reader.stop()
                if self.live:
                    self.dropped = self._reader.dropped
                self._reader = None

    def close(self) -> None:
        """Stop the reading thread, if any, and release every capture that has ``release()``."""
        if self._reader is not None:
            self._reader.stop()
            self._reader = None
        for cap in self.captures:
            if hasattr(cap, "release"):
                cap.release()


def camera_frames(devices: Sequence[int | str], rig: StereoRig, *, side_by_side: bool = False, calibration=None,
                  opener: Callable = cv2.VideoCapture, timeout_s: float = CAMERA_TIMEOUT_S) -> CaptureFrames:
    """Live frames from one side-by-side camera or two cameras (device numbers, paths or URLs).

    ``opener`` makes a capture from a device (``cv2.VideoCapture``; tests pass a fake).
    """
    devices = list(devices)
    if side_by_side != (len(devices) == 1):
        raise UserError("--camera takes two devices (e.g. 0,1), or one with --side-by-side")
    w, h = calibration.image_size if calibration is not None else (rig.width, rig.height)
    size = (2 * w, h) if side_by_side else (w, h)
    captures = []
    try:
        for d in devices:
            captures.append(_open_camera(d, size, opener))
    except Exception:
        for cap in captures:
            cap.release()
        raise
    return CaptureFrames(captures, [f"camera {d}" for d in devices], rig, side_by_side=side_by_side,
                         calibration=calibration, live=True, timeout_s=timeout_s)


def video_pair_frames(left: str | os.PathLike, right: str | os.PathLike, rig: StereoRig, *,
                      calibration=None) -> CaptureFrames:
    """Frames from a left and a right video file of the same length."""
    caps = [_open_video(left)]
    try:
        caps.append(_open_video(right))
    except Exception:
        caps[0].release()
        raise
    return CaptureFrames(caps, [Path(left).name, Path(right).name], rig, calibration=calibration)


def side_by_side_video_frames(path: str | os.PathLike, rig: StereoRig, *, calibration=None) -> CaptureFrames:
    """Frames from one video file holding left and right images side by side."""
    return CaptureFrames([_open_video(path)], [Path(path).name], rig, side_by_side=True, calibration=calibration)
