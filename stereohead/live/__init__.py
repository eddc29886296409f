"""Frames in and poses out: image files, datasets, cameras, videos; CSV, JSON, video, live view.

:mod:`~stereohead.live.sources` (frame sources of files and datasets),
:mod:`~stereohead.live.capture` (cameras and videos, rectified on the fly),
:mod:`~stereohead.live.select` (the source a command line names),
:mod:`~stereohead.live.outputs` (the estimator over a source, rows and video out),
:mod:`~stereohead.live.draw` (pose axes on an image) and
:mod:`~stereohead.live.view` (the Rerun live view).
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.live.sources": ("Frame", "FrameSource", "ImagePairFrames", "DatasetFrames"),
    "stereohead.live.capture": ("camera_frames", "video_pair_frames", "side_by_side_video_frames"),
    "stereohead.live.outputs": ("run_estimator",),
})
