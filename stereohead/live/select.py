"""The frame source a user names: a dataset, image files, cameras or videos, with its rig.

:class:`InputChoice` holds what a command line (or a program) asks for; its
:meth:`~InputChoice.check` refuses contradictory or incomplete requests with one
line. Datasets and image files open at once with their rig
(:meth:`~InputChoice.open_files`); for cameras and videos
:meth:`~InputChoice.live_rig` finds the rig and the calibration that rectifies the
frames without opening a device, and :meth:`~InputChoice.open_live` opens it. A
camera run checks its model between the two, so no device is opened for a run
that is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

from stereohead.errors import UserError
from stereohead.rig import StereoRig

__all__ = ["InputChoice"]


@dataclass(frozen=True)
class InputChoice:
    """One input of the estimator, as ``stereohead estimate`` takes it.

    Attributes
    ----------
    dataset : str, optional
        Rendered dataset folder (its rig is used unless ``rig`` is given).
    left, right : str, optional
        Globs of left and right image files (with ``rig``).
    camera : str, optional
        ``DEV[,DEV]``: two devices, or one with ``side_by_side``.
    side_by_side : bool
        The one camera delivers left and right side by side.
    video_pair : (str, str), optional
        Left and right video files.
    side_by_side_video : str, optional
        One video file with left and right side by side.
    rig : str, optional
        Rig file (or dataset folder) whose rig to use.
    rectified : bool
        Camera and video frames come rectified: take them as they are.
    """

    dataset: str | None = None
    left: str | None = None
    right: str | None = None
    camera: str | None = None
    side_by_side: bool = False
    video_pair: tuple[str, str] | None = None
    side_by_side_video: str | None = None
    rig: str | None = None
    rectified: bool = False

    @property
    def live(self) -> bool:
        """A camera or a video (frames to rectify, a validated model needed) rather than renders or files."""
        return self.camera is not None or self.video_pair is not None or self.side_by_side_video is not None

    def check(self) -> None:
        """ValueError unless exactly one input is named, with what it needs."""
        inputs = {"a dataset folder": self.dataset is not None, "--left/--right": bool(self.left or self.right),
                  "--camera": self.camera is not None, "--video-pair": self.video_pair is not None,
                  "--side-by-side-video": self.side_by_side_video is not None}
        chosen = [k for k, v in inputs.items() if v]
        if len(chosen) != 1:
            raise UserError("give one input: a dataset folder, --left GLOB --right GLOB --rig RIG, --camera "
                             "DEV[,DEV], --video-pair L R or --side-by-side-video V"
                             + (f" (got {' and '.join(chosen)})" if chosen else ""))
        if self.side_by_side and self.camera is None:
            raise UserError("--side-by-side goes with --camera (for a file use --side-by-side-video)")
        if self.dataset is None and not self.live and (self.left is None or self.right is None or self.rig is None):
            raise UserError("image pairs need all three of --left GLOB, --right GLOB and --rig RIG")

    def open_files(self):
        """``(FrameSource, StereoRig)`` of a dataset or image files: the source, opened once, and its rig.

        The rig is ``rig`` when given, else the dataset's; close the source when done.
        """
        from stereohead.runtime.estimator import as_rig

        if self.live:
            raise UserError("cameras and videos open with live_rig() and open_live()")
        if self.dataset is not None:
            from stereohead.live.sources import DatasetFrames

            source = DatasetFrames(self.dataset)  # a missing folder is the first error named
            return source, (as_rig(self.rig) if self.rig else source.rig)
        from stereohead.live.sources import ImagePairFrames

        rig = as_rig(self.rig)
        return ImagePairFrames(self.left, self.right, rig), rig

    def live_rig(self):
        """``(StereoRig, StereoCalibration or None)`` of a camera or video run, no device opened.

        The calibration rectifies the frames; None when they come rectified.
        """
        from stereohead.live.capture import live_rig

        return live_rig(self.rig, self.rectified)

    def open_live(self, rig: StereoRig, calibration=None):
        """The camera or video source (:class:`~stereohead.live.capture.CaptureFrames`); close it when done."""
        from stereohead.live.capture import camera_frames, parse_devices, side_by_side_video_frames, video_pair_frames

        if self.camera is not None:
            return camera_frames(parse_devices(self.camera), rig, side_by_side=self.side_by_side,
                                 calibration=calibration)
        if self.video_pair is not None:
            return video_pair_frames(*self.video_pair, rig, calibration=calibration)
        if self.side_by_side_video is not None:
            return side_by_side_video_frames(self.side_by_side_video, rig, calibration=calibration)
        raise UserError("a dataset or image files open with open_files()")
