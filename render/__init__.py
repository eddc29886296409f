"""Rendering of labelled stereo head datasets with Mitsuba 3.

:mod:`~stereohead.render.config` (the settings), :mod:`~stereohead.render.runner`
(the resumable run), :mod:`~stereohead.render.worker` (one process's scene),
:mod:`~stereohead.render.ray_backend` (shards on a Ray cluster). The dataset it
writes is read by :func:`stereohead.open_dataset`, which needs no Mitsuba.
"""
