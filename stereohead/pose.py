"""Head-pose convention: the one definition of pan, tilt and roll.

The *head frame* is a right-handed frame fixed to the head. At zero pose it is
aligned with the camera frame (OpenCV axes: x right in the image, y down,
z forward, away from the camera): the face looks straight into the camera along
-z, the top of the head points along -y. A head point ``p_head`` has camera
coordinates ``R @ p_head`` (plus the head position), with

    R = R_pan @ R_tilt @ R_roll

applied intrinsically in that order: pan about the vertical (camera y) axis,
then tilt about the head's rotated left-right axis, then roll about the head's
rotated front-back axis. Signs, as a person looking at the image sees them:

* pan > 0: the nose turns towards image right (+x);
* tilt > 0: the nose turns up in the image (-y), the person looks up;
* roll > 0: the top of the head turns towards image right (clockwise in the image).

Angles are in degrees. Pan and roll are defined on (-180, 180], tilt on
[-90, 90]; the decomposition is unique for |tilt| < 90.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ANGLES = ("pan", "tilt", "roll")

#: Head-frame directions used to state (and test) the convention.
NOSE_DIRECTION = np.array([0.0, 0.0, -1.0])
UP_DIRECTION = np.array([0.0, -1.0, 0.0])
#: Signs of (pan, tilt, roll) under a left-right mirror of the image (camera x -> -x):
#: the mirror image of a head at (pan, tilt, roll) is a head at (-pan, tilt, -roll).
MIRROR_SIGNS = np.array([-1.0, 1.0, -1.0])


@dataclass(frozen=True)
class Pose:
    """A head pose in degrees; see the module docstring for the convention."""

    pan: float
    tilt: float
    roll: float

    def as_array(self) -> np.ndarray:
        """``[pan, tilt, roll]`` as a float64 (3,) array, degrees."""
        return np.array([self.pan, self.tilt, self.roll], dtype=np.float64)

    def matrix(self) -> np.ndarray:
        """The 3x3 rotation of this pose, head frame to camera frame (:func:`pose_to_matrix`)."""
        return pose_to_matrix(self.pan, self.tilt, self.roll)


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def pose_to_matrix(pan: float, tilt: float, roll: float) -> np.ndarray:
    """Rotation taking head-frame vectors to camera-frame vectors.

    Parameters
    ----------
    pan, tilt, roll : float
        Angles in degrees (see module docstring for order and signs).

    Returns
    -------
    R : (3, 3) ndarray
    """
    p, t, r = np.radians([pan, tilt, roll])
    # The standard right-handed rotations about y and x turn the nose (-z)
    # towards -x and +y; the convention wants +x and -y, hence the minus signs.
    return _rot_y(-p) @ _rot_x(-t) @ _rot_z(r)


def matrix_to_pose(R: np.ndarray) -> Pose:
    """Inverse of :func:`pose_to_matrix` (unique for |tilt| < 90 degrees).

    Parameters
    ----------
    R : (3, 3) array_like
        A rotation matrix, head frame to camera frame.
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"expected a 3x3 rotation matrix, got shape {R.shape}")
    # With Ry(-p) Rx(-t) Rz(r): R[1,2] = sin t, R[0,2] = -sin p cos t,
    # R[2,2] = cos p cos t, R[1,0] = cos t sin r, R[1,1] = cos t cos r.
    tilt = np.degrees(np.arcsin(np.clip(R[1, 2], -1.0, 1.0)))
    pan = np.degrees(np.arctan2(-R[0, 2], R[2, 2]))
    roll = np.degrees(np.arctan2(R[1, 0], R[1, 1]))
    return Pose(float(pan), float(tilt), float(roll))


def check_pose(pan: float, tilt: float, roll: float) -> None:
    """Raise ``ValueError`` naming the angle if a pose lies outside the convention's domain."""
    for name, value, lo, hi in (("pan", pan, -180, 180), ("tilt", tilt, -90, 90), ("roll", roll, -180, 180)):
        if not np.isfinite(value) or value < lo or value > hi:
            raise ValueError(f"{name}={value} deg is outside [{lo}, {hi}] deg")
