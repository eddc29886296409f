"""Real stereo cameras: calibration, rig files and other formats, rectification.

:mod:`~stereohead.camera.calibrate` (chessboard or ChArUco pairs to a calibration),
:mod:`~stereohead.camera.rigfile` (the rig file: a rectified rig with its calibration),
:mod:`~stereohead.camera.formats` (OpenCV, ROS, Kalibr and ZED files) and
:mod:`~stereohead.camera.rectify` (raw pairs to rectified ones).
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.camera.rigfile": ("StereoCalibration", "load_rig", "save_rig", "load_calibration"),
    "stereohead.camera.calibrate": ("Board", "calibrate_stereo"),
    "stereohead.camera.rectify": ("rectify_folder",),
    "stereohead.camera.formats": ("convert", "read_calibration", "write_calibration"),
})
