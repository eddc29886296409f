"""The estimator at run time: front end, pose network and Kalman filter, frame after frame.

:mod:`~stereohead.runtime.estimator` (:class:`Estimator`) and
:mod:`~stereohead.runtime.tracking` (the Kalman filter over the angles).
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.runtime.estimator": ("Estimator", "EstimateResult"),
    "stereohead.runtime.tracking": ("FilterSettings", "PoseFilter"),
})
