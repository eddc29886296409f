"""Automatic head detection in the left image of a stereo pair (robot side, never sees ground truth).

Three methods, two after the two seed papers (each module's docstring says how it works):

``disparity`` (:class:`DisparityHeadDetector`, :mod:`stereohead.frontend.detect.disparity`)
    The head as the top of a disparity mass whose real-world size fits a head
    (Jun, Park and Lee, section 2.3); stateless between frames. The default.
``skin`` (:class:`SkinHeadDetector`, :mod:`stereohead.frontend.detect.skin`)
    An adaptive skin colour model started from a Viola-Jones face, its blobs
    checked at their stereo depth (Seemann, Nickel and Stiefelhagen, section 2.1.1).
``net`` (:class:`NetHeadDetector`, :mod:`stereohead.frontend.detect.net`)
    A small convolutional net's head map from the matcher's disparity and the gray
    image, learnt on renders, its blobs checked at their stereo depth.

What both share (:class:`~stereohead.frontend.detect.base.HeadSizeModel`,
:class:`~stereohead.frontend.detect.base.HeadDetection`,
:func:`~stereohead.frontend.detect.base.box_iou`) is in
:mod:`stereohead.frontend.detect.base`, the disparity detector's masses (the feature map
split where the disparity jumps) in :mod:`~stereohead.frontend.detect.masses`, its
measurements of a mass in :mod:`~stereohead.frontend.detect.candidate`, what a distance band
changes in it (close range, someone in front) in :mod:`~stereohead.frontend.detect.band` and its
face cue in :mod:`~stereohead.frontend.detect.face`, with MediaPipe's BlazeFace face detector in
:mod:`stereohead.frontend.detect.blazeface`. This package holds the registry of the
methods (:data:`DETECTORS`, :data:`DEFAULT_DETECTOR`, :func:`make_detector`), its
own code; the classes are imported from their modules.

All three report "no head" (``found=False``) rather than inventing one. The disparity
method cannot see a head where the matcher gives no disparity: left of the
column a head's own disparity away from the left border (the right camera does
not see it there), or, with ``StereoSettings(match_border=False)``, in the whole
band of ``num_disparities`` columns at the left border, where a head is then
reported as not found. Boxes are
``x0, y0, x1, y1`` int32 with exclusive ends, in left-image pixels, meant to
cover the whole head (hair and ears included, neck excluded) like the
ground-truth ``head_box`` of :mod:`stereohead.data.renders`.
"""

from __future__ import annotations

from stereohead.errors import UserError
from stereohead.frontend.detect.disparity import DisparityHeadDetector
from stereohead.frontend.detect.net import NetHeadDetector
from stereohead.frontend.detect.skin import SkinHeadDetector
from stereohead.rig import StereoRig

__all__ = ["DETECTORS", "DEFAULT_DETECTOR", "make_detector"]

DETECTORS = {"disparity": DisparityHeadDetector, "skin": SkinHeadDetector, "net": NetHeadDetector}
#: The method that measured better (docs/benchmarks.md, "Stereo and detection"): on random-pose
#: frames the skin detector must start from a frontal Viola-Jones face every time.
DEFAULT_DETECTOR = "disparity"


def make_detector(name: str, rig: StereoRig, **options):
    """A new detector of method ``name`` (a key of :data:`DETECTORS`) for ``rig``."""
    try:
        cls = DETECTORS[name]
    except (KeyError, TypeError):
        raise UserError(f"unknown head detection method {name!r}; choose one of {', '.join(DETECTORS)}") from None
    return cls(rig, **options)
