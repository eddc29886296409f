"""Head windows: rendering only the part of both views that a head's pattern needs.

A pattern is 24x32 cells of the head, and its stereo matching needs the head, the
part of the second view its disparity reaches and a margin for the matcher's
aggregation: a few per cent of a 640x480 frame. ``stereohead render --window head`` renders, for each
sample, only that window of both views, with the full frame's camera: the window
is a crop of the same image (:meth:`StereoRig.cropped <stereohead.rig.StereoRig.cropped>`),
so labels, depth, the rig and the disparities are those of the full frame.

The window of one sample (:meth:`WindowPlan.window`) is the head's box, projected
from the posed head mesh before rendering, widened by :attr:`WindowPlan.box_margin`
on every side (a box with a detector's error still lies inside), by a *lead* on the
side the second view's head lies (the left for a horizontal rig, the top for a
vertical one), and by :attr:`WindowPlan.margin_px` all round. The lead
(:attr:`WindowPlan.lead`) is either the head's own disparity, widened for what may
stand in front of the face (``"head"``, the default): the second view's head lies
that far to the side, and the matcher's border matching
(``StereoSettings.match_border``) gives pixels nearer the window's edge than the
search range their disparity; or the matcher's whole search range (``"search"``,
the windows of earlier datasets). Far heads have a small disparity, so the head's
own lead makes their windows a fraction of the size. A window's size is rounded up to
:data:`SIZE_STEP_PX` so that Mitsuba meets few film sizes (each new one compiles its
kernels once). Both views get the same window: the
same pixel rows and columns of each camera.

Auto exposure meters the whole frame, as a camera does: a small render of the
full frame (:data:`METER_SCALE`, :data:`METER_SPP`) sets the exposure and white
balance with which the window is captured.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from stereohead.frontend.stereo import StereoSettings, nearest_depth
from stereohead.rig import StereoRig

#: Render modes a dataset can have: None (full frames) or one of these.
WINDOWS = ("head",)
#: Largest extent of a rendered head's box (hair and tilt included), metres at the depth of the
#: head's centre; measured on renders of every scenario, with room to spare.
HEAD_EXTENT_M = 0.45
#: Nearest a head's centre comes to the camera in front of its band's near end (the band is
#: measured to the head's pivot), metres.
PIVOT_TO_CENTRE_M = 0.05
#: Share of the head box's width and of its height added on each side, for the boxes a detector gives:
#: about the 95th percentile of the default detector's measured box errors
#: (stereohead/patterns/box_errors.json), which errs more in height than in width.
BOX_MARGIN = (0.15, 0.3)
#: Pixels all round the window for the matcher: its block, aggregation paths and fill.
MATCH_MARGIN_PX = 16
#: What the window holds beside the head for the second view (:attr:`WindowPlan.lead`).
LEADS = ("head", "search")
#: A ``"head"`` lead is the nearest head point's disparity times ``1 +`` this, plus :data:`LEAD_PAD_PX`:
#: a hand in front of the face stands nearer than the head.
LEAD_SHARE = 0.35
LEAD_PAD_PX = 4
#: Window sizes are multiples of this many pixels.
SIZE_STEP_PX = 16
#: The metering frame is the full frame scaled by this factor, rendered with this many samples per pixel.
METER_SCALE = 0.125
METER_SPP = 4


def _round_up(value: float, step: int) -> int:
    return int(step * math.ceil(value / step))


@dataclass(frozen=True)
class WindowPlan:
    """How the windows of a dataset are cut (recorded in its manifest).

    Parameters
    ----------
    search_px : int
        The matcher's search range (``StereoSettings.num_disparities``) the window must
        hold beside the head.
    margin_px : int
        Pixels added all round for the matcher.
    box_margin : (x, y)
        Share of the head box's width and of its height added on each side.
    capacity : (width, height)
        The largest window of the dataset (its stored image size): the window of the
        biggest head at the band's near end.
    lead : {"head", "search"}
        What the window holds beside the head for the second view: the head's own
        disparity (:data:`LEAD_SHARE`, :data:`LEAD_PAD_PX`; at most ``search_px``), or the
        whole search range. Plans recorded before the choice existed are ``"search"``.
    """

    search_px: int
    capacity: tuple[int, int]
    margin_px: int = MATCH_MARGIN_PX
    box_margin: tuple[float, float] = BOX_MARGIN
    lead: str = "head"

    def __post_init__(self) -> None:
        if self.lead not in LEADS:
            raise ValueError(f"window lead must be one of {LEADS}, not {self.lead!r}")

    @classmethod
    def for_band(cls, rig: StereoRig, band: tuple[float, float], margin_px: int = MATCH_MARGIN_PX,
                 box_margin: tuple[float, float] = BOX_MARGIN, lead: str = "head") -> "WindowPlan":
        """The plan for heads ``band = (lo, hi)`` metres from ``rig``, searched as the front end searches them."""
        search = StereoSettings.for_rig(rig, nearest_depth(band)).num_disparities
        near = max(float(band[0]) - PIVOT_TO_CENTRE_M, HEAD_EXTENT_M)
        extent = HEAD_EXTENT_M * max(rig.fx, rig.fy) / near
        plan = cls(search, (rig.width, rig.height), int(margin_px), tuple(float(m) for m in box_margin), lead)
        # the capacity holds the whole search range beside the biggest head, whatever the lead
        w, h = plan._size(extent, extent, rig.orientation, search)
        return replace(plan, capacity=(min(w, rig.width), min(h, rig.height)))

    def _size(self, box_w: float, box_h: float, orientation: str, lead_px: int) -> tuple[int, int]:
        w = box_w * (1 + 2 * self.box_margin[0]) + 2 * self.margin_px
        h = box_h * (1 + 2 * self.box_margin[1]) + 2 * self.margin_px
        if orientation == "horizontal":
            w += lead_px
        else:
            h += lead_px
        return _round_up(w, SIZE_STEP_PX), _round_up(h, SIZE_STEP_PX)

    def lead_px(self, rig: StereoRig, nearest_m: float | None = None) -> int:
        """Pixels the window holds beside the head for the second view.

        ``nearest_m``: depth of the head's nearest point in the camera, metres; without it
        (or with a ``"search"`` lead) the whole search range. Never more than :attr:`search_px`.
        """
        if self.lead == "search" or nearest_m is None:
            return self.search_px
        if not (math.isfinite(nearest_m) and nearest_m > 0):
            raise ValueError(f"the head's nearest depth must be a positive number of metres, not {nearest_m!r}")
        disparity = rig.disparity_focal * rig.baseline / float(nearest_m)
        return min(self.search_px, int(math.ceil(disparity * (1 + LEAD_SHARE) + LEAD_PAD_PX)))

    def window(self, rig: StereoRig, head_box, nearest_m: float | None = None) -> tuple[int, int, int, int]:
        """The window ``(x0, y0, x1, y1)`` (exclusive ends) of the frame for a head in ``head_box``.

        ``head_box`` is ``(x0, y0, x1, y1)`` in full-frame pixels (it may reach beyond the
        frame); ``nearest_m`` the depth of the head's nearest point (:meth:`lead_px`). The
        window lies inside the frame and is at most :attr:`capacity`.
        """
        bx0, by0, bx1, by1 = (float(v) for v in head_box)
        lead = self.lead_px(rig, nearest_m)
        w, h = self._size(bx1 - bx0, by1 - by0, rig.orientation, lead)
        w, h = min(w, self.capacity[0]), min(h, self.capacity[1])
        # the head's part of the window: the box with its margins, the lead before it
        lead_x = lead if rig.orientation == "horizontal" else 0
        lead_y = lead if rig.orientation == "vertical" else 0
        cx = 0.5 * (bx0 + bx1) - 0.5 * lead_x
        cy = 0.5 * (by0 + by1) - 0.5 * lead_y
        x0 = int(np.clip(round(cx - w / 2), 0, rig.width - w))
        y0 = int(np.clip(round(cy - h / 2), 0, rig.height - h))
        return x0, y0, x0 + w, y0 + h

    def to_dict(self) -> dict:
        """The plan as plain data for a manifest.

        A ``"search"`` lead is left out, as in plans recorded before the choice existed.
        """
        d = asdict(self)
        d["capacity"], d["box_margin"] = list(self.capacity), list(self.box_margin)
        if self.lead == "search":
            del d["lead"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "WindowPlan":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["search_px"]), tuple(int(v) for v in d["capacity"]), int(d["margin_px"]),
                   tuple(float(v) for v in d["box_margin"]), str(d.get("lead", "search")))


def projected_box(rig: StereoRig, points_cam: np.ndarray) -> tuple[float, float, float, float]:
    """Pixel box ``(x0, y0, x1, y1)`` of left-camera points (those in front of the camera)."""
    p = np.asarray(points_cam, np.float64)
    p = p[p[:, 2] > 1e-3]
    if not len(p):
        return 0.0, 0.0, float(rig.width), float(rig.height)
    uv = rig.project(p)
    return float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()) + 1.0, float(uv[:, 1].max()) + 1.0


def metering_rig(rig: StereoRig) -> StereoRig:
    """The full frame at :data:`METER_SCALE`: what auto exposure looks at for a window render."""
    s = METER_SCALE
    w, h = max(8, round(rig.width * s)), max(8, round(rig.height * s))
    sx, sy = w / rig.width, h / rig.height
    return StereoRig(w, h, rig.fx * sx, rig.fy * sx, (rig.cx + 0.5) * sx - 0.5, (rig.cy + 0.5) * sy - 0.5,
                     rig.baseline, rig.orientation)
