"""Frames in and poses out: image files, datasets, cameras, videos; CSV, JSON, video, live view.

:mod:`~stereohead.live.sources` (frame sources of files and datasets),
:mod:`~stereohead.live.capture` (cameras and videos, rectified on the fly),
:mod:`~stereohead.live.select` (the source a command line names),
:mod:`~stereohead.live.outputs` (the estimator over a source, rows and video out),
:mod:`~stereohead.live.draw` (pose axes on an image) and
:mod:`~stereohead.live.view` (the Rerun live view).
"""
