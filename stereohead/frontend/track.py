"""Where to look for a head that was found in the last frame (robot side).

Between two frames of a camera a head moves a little across the image and a little
nearer or farther. So after a full detection the front end matches only a window
about the last head box, over only the disparities up to the nearest the head can
come (:func:`stereohead.frontend.stereo.window_disparity`), at the smallest image size
that keeps the head enough pixels, and looks for the head in that window alone. A
full detection runs again every ``redetect_every`` frames and whenever the window
holds no head. This module says which window, which disparities and which size;
:class:`stereohead.frontend.pipeline.FrontEnd` does the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereohead.errors import UserError
from stereohead.rig import StereoRig

__all__ = ["TrackSettings", "head_window"]


@dataclass(frozen=True)
class TrackSettings:
    """How a found head is followed between full detections.

    Attributes
    ----------
    margin : float
        The window is the last head box grown by this share of its width and height
        on every side: room for the head's motion and for the surroundings the
        detector weighs a head against.
    disparity_share : float
        Disparities searched: from 0 (the room behind) to the last head's own times
        ``1 + disparity_share`` (its face stands in front of its centre, and it may come
        nearer), plus ``disparity_pad_px``.
    disparity_pad_px : float
        Pixels added to the search (a far head's disparity is small).
    head_pixels : int
        The window is matched at 1/2 or 1/4 of the image size where the last head box
        stays at least this many pixels wide there: a near head is large, and matching
        costs about the cube of the size.
    redetect_every : int
        A full detection at least once in this many frames: a person who comes
        nearer than the tracked one, or a tracked box stuck on the wrong mass, is
        seen within that many frames.
    coarse_redetect : bool
        A full detection after a head whose window was matched at 1/2 size or less
        (the periodic one, or after a window that held none) matches the whole frame
        at 1/2 size too: a person near enough to be followed there keeps the pixels
        the detector needs, and a farther one is found by the full-size detection
        of the frame after one without a head.
    face_cue : bool
        Where no disparity mass in the window holds a head (a hand raised to the face
        joins its mass), ask the detector's face cue on the window before a full
        detection, which would ask it on the whole frame. Only for a detector whose
        face cue is on. Off by default: on the sequences of training people it was
        chosen on, it found no head more and made a desk's frames slower
        (docs/benchmarks.md, estimator speed at any distance).
    """

    margin: float = 0.5
    disparity_share: float = 0.35
    disparity_pad_px: float = 3.0
    head_pixels: int = 40
    redetect_every: int = 10
    coarse_redetect: bool = True
    face_cue: bool = False

    def __post_init__(self) -> None:
        if not (self.margin >= 0):
            raise UserError(f"margin must be >= 0, not {self.margin!r}")
        if not (0 < self.disparity_share < 1):
            raise UserError(f"disparity_share must lie in (0, 1), not {self.disparity_share!r}")
        if not (self.disparity_pad_px >= 0):
            raise UserError(f"disparity_pad_px must be >= 0, not {self.disparity_pad_px!r}")
        if not (isinstance(self.head_pixels, (int, np.integer)) and self.head_pixels >= 8):
            raise UserError(f"head_pixels must be an int >= 8, not {self.head_pixels!r}")
        if not (isinstance(self.redetect_every, (int, np.integer)) and self.redetect_every >= 1):
            raise UserError(f"redetect_every must be an int >= 1, not {self.redetect_every!r}")
        for name in ("coarse_redetect", "face_cue"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise UserError(f"{name} must be true or false, not {getattr(self, name)!r}")


def head_window(box: np.ndarray, depth: float, rig: StereoRig, settings: TrackSettings,
                max_disparity: float) -> tuple[tuple[int, int, int, int], float, int]:
    """Where and how to match for a head last seen in ``box`` at ``depth`` m.

    Parameters
    ----------
    box : (4,) int
        ``x0, y0, x1, y1`` (exclusive ends) of the last head, left-image pixels.
    depth : float
        Its median depth, metres.
    rig : StereoRig
    settings : TrackSettings
    max_disparity : float
        The full search's end, pixels: the window's search never reaches beyond it.

    Returns
    -------
    window : (x0, y0, x1, y1)
        Clipped to the image.
    reach : float
        Disparities ``[0, reach)`` to search, full-size pixels.
    scale : {1, 2, 4}
        Match at ``1 / scale`` of the image size.
    """
    x0, y0, x1, y1 = (float(v) for v in box)
    grow_x, grow_y = settings.margin * (x1 - x0), settings.margin * (y1 - y0)
    window = (max(0, int(x0 - grow_x)), max(0, int(y0 - grow_y)),
              min(rig.width, int(np.ceil(x1 + grow_x))), min(rig.height, int(np.ceil(y1 + grow_y))))
    disparity = rig.disparity_focal * rig.baseline / float(depth)
    reach = min(float(max_disparity), disparity * (1 + settings.disparity_share) + settings.disparity_pad_px)
    scale = next(s for s in (4, 2, 1) if s == 1 or (x1 - x0) / s >= settings.head_pixels)
    return window, reach, scale
