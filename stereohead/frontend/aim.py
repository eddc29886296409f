"""Patterns seen by a virtual camera aimed at the head (the real-faces issue's item 4).

A crop of the image shows the head as seen along the ray through it, while a pose label
is the pose against the camera's axes: a head well off the optical axis that faces the
camera has a pan or tilt as large as its angle off the axis, and a frontal-looking crop.
With ``aim="head"`` the pattern is instead sampled in a *virtual camera* with the rig's
focal length, at the camera's centre, turned to look straight at the head's box centre:
the image is resampled through the homography of that rotation and the depth is
re-expressed as the virtual camera's z. The networks then learn and predict the pose
against the aimed camera (:func:`aimed_pose`), which looks the same wherever the head is
in the image, and the estimator turns the answer back into the camera's frame
(:func:`camera_pose`).

The aimed camera is turned as a pan-tilt head turns a camera: first about the camera's
vertical (y) axis, then about its own new horizontal axis, so its x axis stays in the
camera's x-z plane and a head on the horizontal or vertical through the principal point
gets no roll. ``aim="camera"`` (:data:`DEFAULT_AIM`) is the crop as the camera sees it,
what every model before this one was trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereohead.pose import matrix_to_pose, pose_to_matrix
from stereohead.rig import StereoRig

__all__ = ["AIMS", "DEFAULT_AIM", "Aim", "check_aim", "layout_aim", "aim_rotation", "aimed_pose", "camera_pose",
           "ray_angles", "box_ray_angles", "remove_ray_share"]

#: Frames a pattern and its pose can be taken in: ``camera`` (the camera's own axes) or ``head``
#: (a virtual camera aimed at the head's box centre).
AIMS = ("camera", "head")
DEFAULT_AIM = "camera"


def check_aim(aim: str) -> str:
    """``aim`` if it is one of :data:`AIMS`; ValueError naming the choices if not."""
    if aim not in AIMS:
        raise ValueError(f"unknown aim {aim!r}; choose one of {', '.join(AIMS)}")
    return aim


def layout_aim(layout: dict | None) -> str:
    """The aim of a recorded pattern layout: the camera's frame where it names none (all layouts before the choice)."""
    return (layout or {}).get("aim", DEFAULT_AIM)


def ray_angles(rig: StereoRig, point) -> tuple[float, float]:
    """Azimuth and elevation (degrees) of the ray through pixel ``point = (u, v)`` (OpenCV pixel centres).

    The angles a pan-tilt head turns a camera by to look along the ray: azimuth right of the
    optical axis about the camera's vertical, then elevation above the camera's x-z plane.
    :func:`aim_rotation` turns by the same two angles.
    """
    u, v = (float(c) for c in point)
    x, y = (u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy
    return math.degrees(math.atan(x)), math.degrees(math.atan2(-y, math.hypot(1.0, x)))


def _box_centre_pixel(box) -> tuple[float, float]:
    """The centre of ``box = (x0, y0, x1, y1)`` (exclusive ends, pixel edges) in OpenCV pixel-centre terms."""
    x0, y0, x1, y1 = (float(v) for v in box)
    # a box's edges are pixel edges: pixel i spans [i, i + 1) and has its centre at i in OpenCV's terms
    return 0.5 * (x0 + x1) - 0.5, 0.5 * (y0 + y1) - 0.5


def box_ray_angles(rig: StereoRig, box) -> tuple[float, float]:
    """:func:`ray_angles` of the centre of ``box = (x0, y0, x1, y1)`` (exclusive ends, pixel edges)."""
    return ray_angles(rig, _box_centre_pixel(box))


def remove_ray_share(pose, angles: tuple[float, float], share: tuple[float, float]) -> np.ndarray:
    """``pose`` (pan, tilt, roll, degrees) less ``share`` of the ray's ``angles`` (azimuth, elevation).

    A net trained on crops as the camera sees them reports part of the head's angle off the
    optical axis into its pose: a crop shows the head along the ray through it, and a head
    facing the camera from the side looks frontal. Fitted over heads across the image, the
    estimated pan is about ``pan + share_pan * azimuth`` and the tilt ``tilt + share_tilt *
    elevation`` (the model's recorded :attr:`~stereohead.model.loading.PoseModel.ray_share`);
    this takes that part off again. Roll is left as it is.
    """
    out = np.array(pose, np.float64, copy=True)
    out[0] -= share[0] * angles[0]
    out[1] -= share[1] * angles[1]
    return out


def aim_rotation(rig: StereoRig, point) -> np.ndarray:
    """The rotation of a camera aimed at pixel ``point = (u, v)`` (OpenCV pixel centres) of ``rig``.

    Returns the (3, 3) matrix taking aimed-camera vectors to camera vectors: its third
    column is the unit ray through ``point``, its first lies in the camera's x-z plane.
    """
    azimuth, elevation = (math.radians(a) for a in ray_angles(rig, point))
    down = -elevation  # the turn about the aimed camera's x axis, whose y points down
    ca, sa, cd, sd = np.cos(azimuth), np.sin(azimuth), np.cos(down), np.sin(down)
    turn_y = np.array([[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]])
    turn_x = np.array([[1.0, 0.0, 0.0], [0.0, cd, sd], [0.0, -sd, cd]])
    return turn_y @ turn_x


def aimed_pose(pose, rotation: np.ndarray) -> np.ndarray:
    """``pose`` (pan, tilt, roll in the camera's frame, degrees) against the aimed camera ``rotation``."""
    p = np.asarray(pose, np.float64)
    return matrix_to_pose(np.asarray(rotation).T @ pose_to_matrix(*p)).as_array()


def camera_pose(pose, rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`aimed_pose`: a pose against the aimed camera back in the camera's frame."""
    p = np.asarray(pose, np.float64)
    return matrix_to_pose(np.asarray(rotation) @ pose_to_matrix(*p)).as_array()


@dataclass(frozen=True)
class Aim:
    """A virtual camera aimed at a head, for sampling a pattern (:func:`~stereohead.frontend.pattern.extract_pattern`).

    Parameters
    ----------
    rig : StereoRig
        The camera of the images sampled (a window's rig for a window, see
        :meth:`StereoRig.cropped <stereohead.rig.StereoRig.cropped>`).
    rotation : (3, 3) array
        Aimed camera to camera (:func:`aim_rotation`).

    The aimed camera has the rig's focal lengths and its principal point at pixel (0, 0)
    of its own image, so aimed pixel coordinates are offsets from the head's ray.
    """

    rig: StereoRig
    rotation: np.ndarray

    @classmethod
    def at_box(cls, rig: StereoRig, box) -> "Aim":
        """The camera aimed at the centre of ``box = (x0, y0, x1, y1)`` (exclusive ends, pixel edges)."""
        return cls(rig, aim_rotation(rig, _box_centre_pixel(box)))

    def to_image(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image pixel coordinates (OpenCV centres) of aimed-camera pixel coordinates ``x, y``."""
        rig, R = self.rig, self.rotation
        d = R @ np.stack([np.asarray(x, np.float64).ravel() / rig.fx, np.asarray(y, np.float64).ravel() / rig.fy,
                          np.ones(np.size(x))])
        shape = np.shape(x)
        return (rig.fx * d[0] / d[2] + rig.cx).reshape(shape), (rig.fy * d[1] / d[2] + rig.cy).reshape(shape)

    def from_image(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Aimed-camera pixel coordinates of image pixel coordinates ``u, v`` (OpenCV centres)."""
        rig, R = self.rig, self.rotation
        d = R.T @ np.stack([(np.asarray(u, np.float64).ravel() - rig.cx) / rig.fx,
                            (np.asarray(v, np.float64).ravel() - rig.cy) / rig.fy, np.ones(np.size(u))])
        shape = np.shape(u)
        return (rig.fx * d[0] / d[2]).reshape(shape), (rig.fy * d[1] / d[2]).reshape(shape)

    def box(self, box) -> np.ndarray:
        """``box`` (image pixel edges, centred on the aim) as the aimed camera sees it, in its pixel edges.

        Centred on the aimed camera's axis, with the width and height of the box's middle
        lines through its centre as the aimed camera sees them: the head's own extent, as
        the image stretches a head off the axis. (The bounds of the box's whole outline would
        be wider: its corners bow outwards under the homography.)
        """
        x0, y0, x1, y1 = (float(v) - 0.5 for v in box)
        cu, cv = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        # the ends of the two middle lines, then the centre
        x, y = self.from_image(np.array([x0, x1, cu, cu, cu]), np.array([cv, cv, y0, y1, cv]))
        half_w, half_h = 0.5 * np.hypot(x[1] - x[0], y[1] - y[0]), 0.5 * np.hypot(x[3] - x[2], y[3] - y[2])
        return np.array([x[4] - half_w, y[4] - half_h, x[4] + half_w, y[4] + half_h]) + 0.5

    def depth_scale(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Factor from a pixel's depth (camera z) to the aimed camera's z of the same point."""
        rig = self.rig
        q = np.stack([(np.asarray(cols, np.float64) - rig.cx) / rig.fx,
                      (np.asarray(rows, np.float64) - rig.cy) / rig.fy, np.ones(np.shape(rows))], axis=-1)
        return q @ self.rotation[:, 2]
