"""World frame and camera poses: the one definition used by every scene module.

World frame
-----------
* metres, right-handed, **z up**; the floor is the plane z = 0;
* a room spans x in [0, W], y in [0, D], z in [0, H]; the wall y = 0 is the
  *front* wall (the camera stands in front of it and looks into the room, along
  +y), y = D the *back* wall, x = 0 the *left* and x = W the *right* wall (as
  seen by that camera).

Camera poses
------------
A camera pose is a 4x4 *camera-to-world* matrix ``T``: its first three columns
are the OpenCV camera axes expressed in world coordinates (x right in the image,
y down in the image, z forward along the optical axis) and its last column holds
the optical centre. A camera-frame point ``p_cam`` is at ``T[:3, :3] @ p_cam +
T[:3, 3]`` in the world. Poses in :mod:`stereohead.scenes` always describe the
LEFT (reference) camera of the rig; :func:`second_camera_to_world` gives the other.

Rig heading
-----------
:func:`rig_pose` uses ``yaw_deg`` about world +z (right-hand rule, so yaw > 0
turns the view to the left seen from above) with **yaw = 0 looking along +y**
(into the room from the front wall), and ``tilt_deg > 0`` looking down.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from stereohead.rig import StereoRig

WORLD_UP = np.array([0.0, 0.0, 1.0])


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"{what} has zero length or is not finite: {v}")
    return v / n


def pose_from_axes(x: np.ndarray, y: np.ndarray, z: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Assemble a 4x4 rigid transform whose columns are the given axes and origin."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world pose of a camera at ``eye`` whose optical axis passes through ``target``.

    Parameters
    ----------
    eye, target : (3,) array_like
        Optical centre and a point on the optical axis, world metres.
    up : (3,) array_like
        World direction that appears *up* (towards -y) in the image; the image
        x axis is kept horizontal with respect to it (no roll).

    Returns
    -------
    T : (4, 4) ndarray
        Columns: camera x (right), y (down), z (forward), optical centre.

    Raises
    ------
    ValueError
        If ``eye == target`` or the viewing direction is parallel to ``up``.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = _unit(np.asarray(target, dtype=np.float64) - eye, "viewing direction")
    up = _unit(np.asarray(up, dtype=np.float64), "up vector")
    # Right = forward x up keeps the image x axis horizontal; down completes the
    # right-handed OpenCV frame (x cross y = z).
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to the up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return pose_from_axes(x, y, z, eye)


def forward_from_yaw_tilt(yaw_deg: float, tilt_deg: float) -> np.ndarray:
    """Unit optical-axis direction for a heading (yaw 0 = +y, yaw > 0 = to the left) and a downward tilt."""
    yaw, tilt = np.radians(yaw_deg), np.radians(tilt_deg)
    return np.array([-np.sin(yaw) * np.cos(tilt), np.cos(yaw) * np.cos(tilt), -np.sin(tilt)])


def yaw_tilt_from_forward(forward: Sequence[float]) -> tuple[float, float]:
    """Inverse of :func:`forward_from_yaw_tilt` (degrees)."""
    f = _unit(np.asarray(forward, dtype=np.float64), "forward")
    yaw = np.degrees(np.arctan2(-f[0], f[1]))
    tilt = np.degrees(np.arcsin(np.clip(-f[2], -1.0, 1.0)))
    return float(yaw), float(tilt)


def rig_pose(position: Sequence[float], yaw_deg: float, tilt_deg: float) -> np.ndarray:
    """Camera-to-world pose of a level (roll-free) camera.

    Parameters
    ----------
    position : (3,) array_like
        Optical centre of the left camera, world metres.
    yaw_deg : float
        Heading about world +z; 0 looks along +y, positive turns left (towards -x).
    tilt_deg : float
        Downward tilt of the optical axis; must lie in (-90, 90).

    Returns
    -------
    T : (4, 4) ndarray
    """
    if not (-90.0 < tilt_deg < 90.0):
        raise ValueError(f"rig tilt {tilt_deg} deg must lie in (-90, 90) deg")
    position = np.asarray(position, dtype=np.float64)
    return look_at(position, position + forward_from_yaw_tilt(yaw_deg, tilt_deg))


def second_camera_to_world(cam_to_world: np.ndarray, rig: StereoRig) -> np.ndarray:
    """Pose of the rig's second camera: the left pose moved by the baseline along camera +x or +y.

    Both cameras share the orientation (the pair is rectified), see :mod:`stereohead.rig`.
    """
    T = np.array(cam_to_world, dtype=np.float64, copy=True)
    T[:3, 3] = T[:3, 3] + T[:3, :3] @ rig.second_camera_offset
    return T


def world_to_camera(cam_to_world: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """Transform (N, 3) world points into the camera frame of ``cam_to_world``."""
    T = np.asarray(cam_to_world, dtype=np.float64)
    p = np.atleast_2d(np.asarray(points_world, dtype=np.float64))
    return (p - T[:3, 3]) @ T[:3, :3]


def project_world(rig: StereoRig, cam_to_world: np.ndarray, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) and depths (N,) of world points seen by the camera ``cam_to_world``."""
    p = world_to_camera(cam_to_world, points_world)
    with np.errstate(divide="ignore", invalid="ignore"):
        return rig.project(p), p[:, 2]


def translation(t: Sequence[float]) -> np.ndarray:
    """4x4 translation matrix."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def rot_z(deg: float) -> np.ndarray:
    """3x3 rotation about world +z by ``deg`` degrees (right-hand rule)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
