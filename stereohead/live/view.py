"""A live view of the estimator in the Rerun viewer (the optional extra ``stereohead[view]``).

Per frame, on the timelines ``frame`` (sequence) and ``time`` (the frame's
timestamp, seconds):

* ``camera``: the left image (JPEG), with ``camera/head`` (the head box) and
  ``camera/axes`` (the pose drawn as axes on the head: forward red, up blue,
  right green, as in the annotated video);
* ``disparity``: the disparity map, colour-coded on the matcher's search range (near is
  warm; no disparity black);
* ``angles/pan``, ``angles/tilt``, ``angles/roll``: the filtered angles over time,
  ``raw/...`` the frame's own network angles, ``head/depth_m`` the head's depth.

Images go as JPEG so that a live view (or a saved ``.rrd``) costs a few
milliseconds and tens of kilobytes per frame, not megabytes.
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from stereohead.errors import UserError
from stereohead.live.draw import pose_axes_2d
from stereohead.rig import StereoRig

__all__ = ["RerunView", "import_rerun"]

_AXIS_COLOURS = [(255, 0, 0), (0, 0, 255), (0, 200, 0)]
_ANGLE_COLOURS = {"pan": (230, 60, 60), "tilt": (60, 120, 230), "roll": (60, 180, 60)}


def import_rerun():
    """The ``rerun`` module; a one-line ValueError saying how to install it when it is missing."""
    try:
        import rerun
    except ModuleNotFoundError:
        raise UserError("--view rerun needs the Rerun SDK: pip install 'stereohead[view]' "
                         "(or pip install rerun-sdk)") from None
    return rerun


def _jpeg(image_rgb: np.ndarray, quality: int) -> bytes:
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise UserError("could not encode a frame for the live view")
    return data.tobytes()


def disparity_image(disparity: np.ndarray, max_disparity: float) -> np.ndarray:
    """RGB colour coding of a disparity map on a fixed scale ``0..max_disparity`` px (NaN: black).

    A fixed scale keeps a colour meaning the same distance from frame to frame.
    """
    valid = disparity == disparity  # not NaN; cheaper than np.isfinite on a frame
    scaled = cv2.convertScaleAbs(np.where(valid, disparity, 0.0), alpha=255.0 / max(float(max_disparity), 1e-6))
    colour = cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO)
    colour[~valid] = 0
    return cv2.cvtColor(colour, cv2.COLOR_BGR2RGB)


def _blueprint():
    """The view's layout: the camera and the disparity side by side, the angles and the depth below."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Vertical(
        rrb.Horizontal(rrb.Spatial2DView(origin="camera", name="camera: head box and pose axes"),
                       rrb.Spatial2DView(origin="disparity", name="disparity")),
        rrb.TimeSeriesView(origin="/", contents=["angles/**", "raw/**"], name="pan / tilt / roll (deg): "
                           "filtered lines, raw points"),
        rrb.TimeSeriesView(origin="head", name="head depth (m)"),
        row_shares=[3, 2, 1]), collapse_panels=True)


class RerunView:
    """Logs each frame's image, head box, pose axes, disparity and angles to Rerun.

    Parameters
    ----------
    rig : StereoRig
        The rectified rig (to draw the pose axes).
    max_disparity : float
        Top of the disparity colour scale, pixels (the matcher's search range).
    save : path, optional
        Write the recording to this ``.rrd`` file (open it later with ``rerun F.rrd``);
        no viewer is started then, so it runs without a display.
    spawn : bool
        Start the Rerun viewer and stream to it (when not saving).
    jpeg_quality : int

    Raises
    ------
    ValueError
        Without the Rerun SDK (one line saying how to install it), or a save path that
        does not end in ``.rrd``.
    """

    def __init__(self, rig: StereoRig, save: str | os.PathLike | None = None, spawn: bool = True,
                 max_disparity: float = 64.0, jpeg_quality: int = 80, application_id: str = "stereohead"):
        rr = import_rerun()
        self.rr, self.rig, self.quality, self.max_disparity = rr, rig, int(jpeg_quality), float(max_disparity)
        self.rec = rr.RecordingStream(application_id)
        layout = _blueprint()
        if save is not None:
            if not str(save).endswith(".rrd"):
                raise UserError(f"--view-save {save}: give a .rrd file name")
            os.makedirs(os.path.dirname(os.path.abspath(save)), exist_ok=True)
            self.rec.save(str(save), default_blueprint=layout)
        elif spawn:
            self.rec.spawn(default_blueprint=layout)
        for name, colour in _ANGLE_COLOURS.items():
            self.rec.log(f"angles/{name}", rr.SeriesLines(colors=[colour], names=name), static=True)
            self.rec.log(f"raw/{name}", rr.SeriesPoints(colors=[colour], names=f"raw {name}", marker_sizes=[2]),
                         static=True)
        self.frames = 0

    def log(self, frame, result, timestamp: float) -> None:
        """Log one frame and its estimate.

        ``frame`` is a :class:`~stereohead.live.sources.Frame`, ``result`` its
        :class:`~stereohead.runtime.estimator.EstimateResult`.
        """
        rr, rec = self.rr, self.rec
        rec.set_time("frame", sequence=int(frame.index))
        rec.set_time("time", duration=float(timestamp))
        rec.log("camera", rr.EncodedImage(contents=_jpeg(frame.left, self.quality), media_type="image/jpeg"))
        if result.box is not None:
            x0, y0, x1, y1 = (float(v) for v in result.box)
            label = ("predicted" if result.predicted
                     else (f"{result.depth:.2f} m" if math.isfinite(result.depth) else ""))
            rec.log("camera/head", rr.Boxes2D(array=[[x0, y0, x1, y1]], array_format=rr.Box2DFormat.XYXY,
                                              colors=[(255, 255, 0)], labels=[label]))
        else:
            rec.log("camera/head", rr.Clear(recursive=False))
        angles = (result.pan, result.tilt, result.roll)
        if result.box is not None and math.isfinite(result.depth) and all(math.isfinite(a) for a in angles):
            x0, y0, x1, y1 = result.box
            centre, ends = pose_axes_2d(self.rig, ((x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2), result.depth, *angles)
            rec.log("camera/axes", rr.LineStrips2D([[centre, end] for end in ends], colors=_AXIS_COLOURS,
                                                   radii=[2.0]))
        else:
            rec.log("camera/axes", rr.Clear(recursive=False))
        if result.frontend is not None:
            colour = disparity_image(result.frontend.dmap.disparity, self.max_disparity)
            rec.log("disparity", rr.EncodedImage(contents=_jpeg(colour, self.quality), media_type="image/jpeg"))
        for name, value in zip(("pan", "tilt", "roll"), angles):
            if math.isfinite(value):
                rec.log(f"angles/{name}", rr.Scalars(value))
        for name, value in zip(("pan", "tilt", "roll"), result.raw):
            if math.isfinite(value):
                rec.log(f"raw/{name}", rr.Scalars(float(value)))
        if math.isfinite(result.depth):
            rec.log("head/depth_m", rr.Scalars(result.depth))
        self.frames += 1

    def close(self) -> None:
        """Flush what is logged (the ``.rrd`` then holds every frame) and close the stream."""
        self.rec.flush()
        self.rec.disconnect()
