"""The estimator's front end: a rectified stereo pair in, a head pattern out (robot side).

:mod:`~stereohead.frontend.residual` (the residual a calibration leaves between the views, measured and undone),
:mod:`~stereohead.frontend.stereo` (disparity and its confidence, of the whole frame or a window),
:mod:`~stereohead.frontend.stereo_settings` (the matcher's settings and search range),
:mod:`~stereohead.frontend.refine` (sub-pixel refinement in the head box),
:mod:`~stereohead.frontend.detect` (automatic head detection),
:mod:`~stereohead.frontend.pattern` (the 24x32 gray and depth patterns),
:mod:`~stereohead.frontend.aim` (patterns seen by a virtual camera aimed at the head),
:mod:`~stereohead.frontend.fusion` (depth averaged over frames) and
:mod:`~stereohead.frontend.cog` (the second paper's network-free yaw), composed for
one camera by :class:`~stereohead.frontend.pipeline.FrontEnd`, which follows a found
head between frames as :mod:`~stereohead.frontend.track` says. None of it reads
ground truth.
"""
