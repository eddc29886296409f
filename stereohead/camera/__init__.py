"""Real stereo cameras: calibration, rig files and other formats, rectification.

:mod:`~stereohead.camera.calibrate` (chessboard or ChArUco pairs to a calibration),
:mod:`~stereohead.camera.rigfile` (the rig file: a rectified rig with its calibration),
:mod:`~stereohead.camera.formats` (OpenCV, ROS, Kalibr and ZED files),
:mod:`~stereohead.camera.rectify` (raw pairs to rectified ones) and
:mod:`~stereohead.camera.resize` (rectified pairs cropped and scaled to a working size).
"""
