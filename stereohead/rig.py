"""Stereo rig calibration in OpenCV's conventions (the code that also runs on the robot).

The *left* camera is the reference camera; its frame is the camera frame of
:mod:`stereohead.pose`. Pairs are rectified: both cameras share the intrinsics
``K`` and have no distortion. The second ("right") camera sits

* ``horizontal`` rig: ``baseline`` metres along +x (to the right), so a point at
  depth z appears ``d = fx * baseline / z`` pixels further *left* in the right
  image: ``x_right = x_left - d``;
* ``vertical`` rig: ``baseline`` metres along +y (below the reference camera),
  so ``y_second = y_reference - d`` with ``d = fy * baseline / z``.

OpenCV's stereo extrinsics map left-camera points into the right camera:
``X_right = R @ X_left + T``; here ``R = I`` and ``T = -offset``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from stereohead.errors import UserError

# The default rig, in the one place its figures stand (the rig's defaults, the render settings and
# the render command's help take them from here): a Videre MEGA-D-like pair, a 6 mm lens on the
# 6.66 mm active width of a 1/2" sensor (1280 px of 5.2 um), about 58 deg across, 9 cm apart, at 320x240.
#: Image size (width, height) in pixels.
DEFAULT_SIZE = (320, 240)
#: Lens focal length, mm.
DEFAULT_FOCAL_LENGTH_MM = 6.0
#: Active sensor width, mm.
DEFAULT_SENSOR_WIDTH_MM = 6.66
#: Horizontal field of view of :meth:`StereoRig.from_fov`, deg (the lens and sensor above give 58.06).
DEFAULT_HFOV_DEG = 58.0
#: Distance between the optical centres, m.
DEFAULT_BASELINE_M = 0.09


@dataclass(frozen=True)
class StereoRig:
    """Intrinsics and baseline of a rectified stereo pair.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy, cx, cy : float
        Pinhole intrinsics in pixels (OpenCV: pixel centres at integer coordinates).
    baseline : float
        Distance between the optical centres, metres.
    orientation : {"horizontal", "vertical"}
        Direction of the baseline, see module docstring.
    """

    width: int = DEFAULT_SIZE[0]
    height: int = DEFAULT_SIZE[1]
    fx: float = 0.0
    fy: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    baseline: float = DEFAULT_BASELINE_M
    orientation: str = "horizontal"

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise UserError(f"rig resolution {self.width}x{self.height} is too small")
        if not (0.005 <= self.baseline <= 2.0):
            raise UserError(f"baseline {self.baseline} m is outside [0.005, 2] m")
        if self.orientation not in ("horizontal", "vertical"):
            raise UserError(f"rig orientation must be 'horizontal' or 'vertical', not {self.orientation!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise UserError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_fov(
        cls,
        width: int = DEFAULT_SIZE[0],
        height: int = DEFAULT_SIZE[1],
        hfov_deg: float = DEFAULT_HFOV_DEG,
        baseline: float = DEFAULT_BASELINE_M,
        orientation: str = "horizontal",
    ) -> "StereoRig":
        """Rig with square pixels, principal point at the image centre and the given horizontal FOV."""
        if not (5.0 <= hfov_deg <= 150.0):
            raise UserError(f"horizontal field of view {hfov_deg} deg is outside [5, 150] deg")
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, fx, fx, (width - 1) / 2.0, (height - 1) / 2.0, baseline, orientation)

    @classmethod
    def from_lens(
        cls,
        width: int = DEFAULT_SIZE[0],
        height: int = DEFAULT_SIZE[1],
        focal_length_mm: float = DEFAULT_FOCAL_LENGTH_MM,
        sensor_width_mm: float = DEFAULT_SENSOR_WIDTH_MM,
        baseline: float = DEFAULT_BASELINE_M,
        orientation: str = "horizontal",
    ) -> "StereoRig":
        """Rig from a lens focal length and the sensor's active width (MEGA-D: 1280 px of 5.2 um)."""
        if focal_length_mm <= 0 or sensor_width_mm <= 0:
            raise UserError("focal length and sensor width must be positive")
        hfov = 2.0 * math.degrees(math.atan(sensor_width_mm / 2.0 / focal_length_mm))
        return cls.from_fov(width, height, hfov, baseline, orientation)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (both cameras share it)."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    @property
    def second_camera_offset(self) -> np.ndarray:
        """Position of the second camera's centre in the left (reference) camera frame, metres."""
        axis = np.array([1.0, 0.0, 0.0]) if self.orientation == "horizontal" else np.array([0.0, 1.0, 0.0])
        return self.baseline * axis

    @property
    def disparity_focal(self) -> float:
        """Focal length (pixels) along the baseline direction."""
        return self.fx if self.orientation == "horizontal" else self.fy

    def depth_to_disparity(self, z: np.ndarray) -> np.ndarray:
        """Disparity in pixels of points at depth ``z`` (metres); NaN where z is not positive."""
        z = np.asarray(z, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(z > 0, self.disparity_focal * self.baseline / z, np.nan)

    def disparity_to_depth(self, d: np.ndarray | float, dtype=np.float64) -> np.ndarray | float:
        """Depth in metres from disparity in pixels, computed in ``dtype``; NaN where d is not positive.

        A Python float gives a Python float (the detectors ask for one blob's depth at a
        time, where an array round trip would cost more than the division).
        """
        if isinstance(d, float) and dtype is np.float64:
            return self.disparity_focal * self.baseline / d if d > 0 else math.nan
        d = np.asarray(d, dtype=dtype)
        out = np.full(d.shape, np.nan, dtype=dtype)
        with np.errstate(invalid="ignore"):
            positive = d > 0
        np.divide(d.dtype.type(self.disparity_focal * self.baseline), d, out=out, where=positive)
        return out

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project (N, 3) left-camera points to (N, 2) pixel coordinates (x, y)."""
        p = np.asarray(points_cam, dtype=np.float64)
        uv = (self.K @ p.T).T
        return uv[:, :2] / uv[:, 2:3]

    def cropped(self, box) -> "StereoRig":
        """The rig of a window ``box = (x0, y0, x1, y1)`` (exclusive ends, pixels) of this rig's images.

        The same cameras: only the principal point moves and the size shrinks, so a point
        projects to the window at its full-frame pixel minus ``(x0, y0)``, and depth and
        disparity are unchanged.
        """
        x0, y0, x1, y1 = (int(v) for v in box)
        if not (0 <= x0 < x1 <= self.width and 0 <= y0 < y1 <= self.height):
            raise ValueError(f"window {x0},{y0},{x1},{y1} is not inside the {self.width}x{self.height} image")
        return StereoRig(x1 - x0, y1 - y0, self.fx, self.fy, self.cx - x0, self.cy - y0, self.baseline,
                         self.orientation)

    def opencv_calibration(self) -> dict:
        """The calibration as OpenCV's ``stereoCalibrate`` reports it: K1, D1, K2, D2, R, T (metres)."""
        return {
            "K1": self.K, "D1": np.zeros(5), "K2": self.K, "D2": np.zeros(5),
            "R": np.eye(3), "T": -self.second_camera_offset,
            "image_size": (self.width, self.height), "baseline": self.baseline,
            "orientation": self.orientation,
        }

    def to_dict(self) -> dict:
        """The rig's fields as a plain dict, field name to value."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "StereoRig":
        """Inverse of :meth:`to_dict`: the rig from a dict's rig fields (any other keys are ignored)."""
        return cls(**{k: d[k] for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline", "orientation")})
