"""Datasets on disk: rendered stereo samples and labelled patterns (numpy only).

:mod:`~stereohead.data.storage` (sharded, resumable, byte-deterministic folders, and their writer),
:mod:`~stereohead.data.reader` (reading such a folder back),
:mod:`~stereohead.data.shards` (the bytes of one shard file),
:mod:`~stereohead.data.files` (atomic writes, checksums, the folder lock),
:mod:`~stereohead.data.errors`, and the two formats stored that way:
:mod:`~stereohead.data.renders` (:func:`~stereohead.data.renders.open_dataset`; a sample's fields and
their checks: :mod:`~stereohead.data.render_fields`) and
:mod:`~stereohead.data.patterns` (:func:`~stereohead.data.patterns.open_patterns`). Reading needs no
Mitsuba, OpenCV or torch.
"""
