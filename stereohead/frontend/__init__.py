"""The estimator's front end: a rectified stereo pair in, a head pattern out (robot side).

:mod:`~stereohead.frontend.stereo` (disparity and its confidence),
:mod:`~stereohead.frontend.refine` (sub-pixel refinement in the head box),
:mod:`~stereohead.frontend.detect` (automatic head detection),
:mod:`~stereohead.frontend.pattern` (the 24x32 gray and depth patterns),
:mod:`~stereohead.frontend.fusion` (depth averaged over frames) and
:mod:`~stereohead.frontend.cog` (the second paper's network-free yaw), composed for
one camera by :class:`~stereohead.frontend.pipeline.FrontEnd`. None of it reads
ground truth.
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.frontend.pipeline": ("FrontEnd", "FrontEndResult"),
    "stereohead.frontend.stereo": ("StereoSettings", "DisparityMap", "compute_disparity", "depth_from_disparity",
                                   "search_range"),
    "stereohead.frontend.refine": ("refine_disparity",),
    "stereohead.frontend.pattern": ("extract_pattern", "pattern_box", "KINDS", "ANCHORS", "DEFAULT_ANCHOR"),
})
