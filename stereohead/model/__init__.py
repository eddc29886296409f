"""Pose models on the robot side: the networks, loading a model folder, its validation record, error metrics.

:mod:`~stereohead.model.networks` (the perceptrons and the CNN),
:mod:`~stereohead.model.folder` (what a model folder holds),
:mod:`~stereohead.model.loading` (:func:`~stereohead.model.loading.load_model`, prediction, the ONNX graph),
:mod:`~stereohead.model.validation` (the record a camera run checks) and
:mod:`~stereohead.model.metrics` (pose errors in degrees, which training and
evaluation both score with). Training lives in :mod:`stereohead.train`, which
this package never imports.
"""
