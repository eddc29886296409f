"""The estimator at run time: front end, pose network and Kalman filter, frame after frame.

:mod:`~stereohead.runtime.estimator` (:class:`~stereohead.runtime.estimator.Estimator`) and
:mod:`~stereohead.runtime.tracking` (the Kalman filter over the angles).
"""
