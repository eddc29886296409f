"""Rendering of labelled stereo head datasets with Mitsuba 3.

:mod:`~stereohead.render.config` (the settings), :mod:`~stereohead.render.recipe`
(what sample i shows), :mod:`~stereohead.render.runner` (the resumable run),
:mod:`~stereohead.render.shard` (a process's state) and
:mod:`~stereohead.render.worker` (its scenes), :mod:`~stereohead.render.scene` (the
Mitsuba scene), :mod:`~stereohead.render.sensor` (radiance to 8-bit images),
:mod:`~stereohead.render.camera_effects` (what a real camera adds to them),
:mod:`~stereohead.render.window` (head windows), :mod:`~stereohead.render.mitsuba_env`
(the variant), :mod:`~stereohead.render.ray_backend` (shards on a Ray cluster),
:mod:`~stereohead.render.bench` (``stereohead bench render``) and
:mod:`~stereohead.render.preview` (contact sheets). The dataset it writes is read by
:func:`stereohead.open_dataset`, which needs no Mitsuba.
"""
