"""Annotated frames: the head box and the estimated pose drawn as axes on the head."""

from __future__ import annotations

import math

import cv2
import numpy as np

from stereohead.pose import pose_to_matrix
from stereohead.rig import StereoRig

__all__ = ["annotate", "pose_axes_2d", "AXIS_LENGTH_M"]

#: Length of the drawn head axes, metres.
AXIS_LENGTH_M = 0.12
# Head axes at zero pose in the camera frame: forward (out of the face, towards the camera),
# the person's up, and image right; drawn red, blue and green.
_AXES = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
_COLOURS_BGR = [(0, 0, 255), (255, 0, 0), (0, 200, 0)]


def pose_axes_2d(rig: StereoRig, centre_px, depth_m: float, pan: float, tilt: float, roll: float,
                 length_m: float = AXIS_LENGTH_M) -> tuple[np.ndarray, np.ndarray]:
    """Image points of the head centre and of its three axis ends.

    Parameters
    ----------
    rig : StereoRig
    centre_px : (2,) float
        Head centre in the left image (pixels).
    depth_m : float
        Its depth, metres.
    pan, tilt, roll : float
        Degrees (:func:`stereohead.pose.pose_to_matrix`).

    Returns
    -------
    centre : (2,) float
    ends : (3, 2) float
        Forward, up and right axis ends.
    """
    u, v = float(centre_px[0]), float(centre_px[1])
    centre = np.array([(u - rig.cx) / rig.fx * depth_m, (v - rig.cy) / rig.fy * depth_m, depth_m])
    R = pose_to_matrix(pan, tilt, roll)
    ends = centre + length_m * (R @ _AXES.T).T
    return rig.project(centre[None])[0], rig.project(ends)


def annotate(left_rgb: np.ndarray, result, rig: StereoRig) -> np.ndarray:
    """The left image (BGR, for OpenCV writers) with the head box, the pose axes and the angles.

    ``result`` is an :class:`~stereohead.runtime.estimator.EstimateResult`.
    """
    image = cv2.cvtColor(np.ascontiguousarray(left_rgb), cv2.COLOR_RGB2BGR) if left_rgb.ndim == 3 \
        else cv2.cvtColor(left_rgb, cv2.COLOR_GRAY2BGR)
    scale = max(1, image.shape[1] // 320)
    if result.box is not None:
        x0, y0, x1, y1 = (int(v) for v in result.box)
        cv2.rectangle(image, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 255), scale)
    angles = [result.pan, result.tilt, result.roll]
    if result.box is not None and math.isfinite(result.depth) and all(math.isfinite(a) for a in angles):
        x0, y0, x1, y1 = result.box
        centre, ends = pose_axes_2d(rig, ((x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2), result.depth, *angles)
        for end, colour in zip(ends, _COLOURS_BGR):
            cv2.line(image, tuple(int(round(c)) for c in centre), tuple(int(round(c)) for c in end), colour,
                     2 * scale, cv2.LINE_AA)
    if math.isfinite(result.pan):
        text = f"pan {result.pan:+.0f}"
        if math.isfinite(result.tilt):
            text += f" tilt {result.tilt:+.0f} roll {result.roll:+.0f}"
        text += " (predicted)" if result.predicted else ""
    else:
        text = "no head"
    cv2.putText(image, text, (4, 14 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale, (255, 255, 255), scale,
                cv2.LINE_AA)
    return image
