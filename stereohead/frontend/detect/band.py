"""What a camera-to-head band changes in the disparity detector (robot side).

A band (``FrontEnd(distance=...)``, ``--distance``) gives the detector its options
(:func:`band_options`): a working space that reaches beyond the band's far end, heads returned
only inside the band, and close range's lower texture threshold for what is near. A band that
reaches near and far at once also asks what stands in front of a far head it chose
(:func:`what_stands_in_front`): the person in front hides the room.
"""

from __future__ import annotations

import numpy as np

from stereohead.frontend.detect.base import HeadDetection, HeadSizeModel
from stereohead.frontend.detect.face import FaceCue, face_detection
from stereohead.frontend.detect.masses import near_share
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["band_options", "near_disparity", "what_stands_in_front", "DEFAULT_MAX_DEPTH_M", "NEAR_BAND_M",
           "NEAR_CONFIDENCE_THRESHOLD", "NEAR_DEPTH_M", "NEARER_FACE_M", "NEAR_MASS_SHARE"]

#: Far end of the working space without a distance band, m (at 5 m a 9 cm baseline gives about 5 px).
DEFAULT_MAX_DEPTH_M = 5.0
#: A band whose nearest head is nearer than this (m) is close range: a head there spans several
#: times the pixels it spans at 2 m, so its skin and hair vary less within one matching block and
#: fewer of its pixels pass the texture confidence; the front end then takes this threshold
#: (chosen on desk renders of training people, see docs/benchmarks.md) for what is nearer than
#: :data:`NEAR_DEPTH_M`.
NEAR_BAND_M = 1.0
NEAR_CONFIDENCE_THRESHOLD = 0.4
#: The near threshold holds for pixels nearer than this (m), the near end of the far scenarios'
#: heads: a far head's mass with it takes in more matching noise and fails its tests, so a band
#: that spans near and far heads keeps the plain threshold beyond.
NEAR_DEPTH_M = 1.5
#: A face at least this much (m) in front of a far head chosen from the disparity is the user's
#: (:func:`what_stands_in_front`).
NEARER_FACE_M = 0.5
#: Matched pixels nearer than :data:`NEAR_DEPTH_M` covering this share of the frame are someone
#: within arm's reach: a far head behind them is the room (:func:`what_stands_in_front`).
NEAR_MASS_SHARE = 0.2


def band_options(distance: tuple[float, float]) -> dict:
    """The disparity detector's constructor options for heads ``distance = (lo, hi)`` m from the camera.

    The working space reaches 1 m beyond ``hi`` (at least :data:`DEFAULT_MAX_DEPTH_M`), so that
    what stands behind a head is seen as farther; heads are returned only inside the band; a band
    whose near end is under :data:`NEAR_BAND_M` takes :data:`NEAR_CONFIDENCE_THRESHOLD` nearer
    than :data:`NEAR_DEPTH_M`.
    """
    lo, hi = (float(d) for d in distance)
    options = {"max_depth": max(DEFAULT_MAX_DEPTH_M, hi + 1.0), "band": (lo, hi)}
    if lo < NEAR_BAND_M:
        options["near_confidence_threshold"] = NEAR_CONFIDENCE_THRESHOLD
    return options


def near_disparity(rig: StereoRig) -> float:
    """The disparity (px) of :data:`NEAR_DEPTH_M` on ``rig``: pixels at or above it are near."""
    return rig.disparity_focal * rig.baseline / NEAR_DEPTH_M


def what_stands_in_front(left: np.ndarray, dmap: DisparityMap, depth: float, band: tuple[float, float] | None,
                         rig: StereoRig, size_model: HeadSizeModel, face_cue: FaceCue | None, jump: float,
                         method: str) -> HeadDetection | None:
    """What stands in front of a head a detector chose ``depth`` m away: a face, no head, or None.

    Asked where the head lies beyond :data:`NEAR_DEPTH_M`, the detector's ``band`` reaches nearer,
    and pixels matched nearer than that cover at least a head's box at 1 m (``size_model`` on
    ``rig``): someone may stand in front. The person in front hides the room, but a real face's
    smooth skin can give no head mass while the room behind gives one. So BlazeFace (of
    ``face_cue``) is asked for a face at least :data:`NEARER_FACE_M` in front of the head, and its
    head wins (a detection of ``method``, its mask within ``2 * jump`` of the face's disparity).
    Where there is none and the near pixels fill at least :data:`NEAR_MASS_SHARE` of the frame
    (someone within arm's reach), the far head is the room behind them: no head. Otherwise None:
    the far head stands.
    """
    if band is None or depth <= NEAR_DEPTH_M or band[0] >= NEAR_DEPTH_M:
        return None
    share = near_share(dmap, near_disparity(rig))
    w, h = size_model.expected_pixels(1.0, rig)
    if share * dmap.disparity.size < w * h:
        return None
    lo = band[0]
    if face_cue is not None and "blazeface" in face_cue.finders and depth - NEARER_FACE_M > lo:
        faces = face_cue.faces(left, dmap, (lo, depth - NEARER_FACE_M), finders=("blazeface",))
        if faces:
            return face_detection(faces[0], dmap, rig, jump, method)
    return HeadDetection.none(method) if share >= NEAR_MASS_SHARE else None
