"""The estimator at run time: front end, pose network and Kalman filter, frame after frame.

:mod:`~stereohead.runtime.estimator` (:class:`~stereohead.runtime.estimator.Estimator`),
:mod:`~stereohead.runtime.tracking` (the Kalman filter over the angles) and
:mod:`~stereohead.runtime.coverage` (the camera a model was trained for, and a warning
when it runs on another).
"""
