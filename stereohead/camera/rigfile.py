"""Rig files: a real camera's calibration and the rectified rig the renderer and the estimator use.

A rig file is JSON::

    {"format": "stereohead-rig", "version": 1,
     "rectified": StereoRig.to_dict(),            # what renders and the estimator see
     "calibration": {                             # optional: how to get there from raw images
         "image_size": [w, h],
         "K1", "D1", "K2", "D2", "R", "T",        # raw intrinsics, distortion, extrinsics
         "R1", "R2", "P1", "P2", "Q"}}            # cv2.stereoRectify's output

in OpenCV's conventions: ``X_second = R @ X_first + T`` (lengths in metres),
``D`` in OpenCV's order ``k1 k2 p1 p2 [k3 ...]``. The rectified rig is the one
:class:`~stereohead.rig.StereoRig` describes: the first camera is the reference,
the second sits ``baseline`` metres to its right (horizontal rig) or below it
(vertical rig). A file without ``calibration`` describes a camera whose images are
already rectified (renders, or a camera that rectifies on board).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from stereohead.data.files import atomic_write
from stereohead.errors import InputNotFoundError, UserError
from stereohead.rig import StereoRig

__all__ = ["FORMAT", "FORMAT_VERSION", "StereoCalibration", "save_rig", "load_rig", "load_calibration",
           "rig_from_projections", "q_matrix"]

FORMAT = "stereohead-rig"
FORMAT_VERSION = 1

#: Matrix keys of the calibration and their shapes (distortion vectors: 4, 5, 8, 12 or 14 long).
_SHAPES = {"K1": (3, 3), "K2": (3, 3), "R": (3, 3), "T": (3,), "R1": (3, 3), "R2": (3, 3),
           "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}
_DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
#: How closely the stored rectified rig must match the calibration's projections (relative).
_AGREEMENT = 1e-6


def rig_from_projections(P1: np.ndarray, P2: np.ndarray, image_size: tuple[int, int]) -> StereoRig:
    """The rectified :class:`StereoRig` that ``cv2.stereoRectify``'s projection matrices describe.

    ``P2 = [K | K @ t]`` with ``t`` the first camera's centre seen from the second:
    ``t = -offset`` of the second camera. ``P2[0, 3] != 0`` is a horizontal rig, ``P2[1, 3] != 0``
    a vertical one (OpenCV picks the axis the baseline mostly lies along).

    Raises
    ------
    ValueError
        When the pixels are not square, the two rectified cameras' intrinsics differ (rectify
        with ``CALIB_ZERO_DISPARITY``), or the second camera sits left of / above the first
        (this package's convention puts it right of / below: swap the two cameras).
    """
    P1, P2 = np.asarray(P1, np.float64), np.asarray(P2, np.float64)
    w, h = (int(v) for v in image_size)
    if not np.allclose(P1[:, :3], P2[:, :3], rtol=1e-9, atol=1e-9):
        raise UserError("the rectified cameras have different intrinsics (P1 and P2 differ in K); "
                         "rectify with cv2.CALIB_ZERO_DISPARITY")
    fx, fy, cx, cy = P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2]
    tx, ty = P2[0, 3] / fx, P2[1, 3] / fy
    orientation = "horizontal" if abs(tx) >= abs(ty) else "vertical"
    shift = tx if orientation == "horizontal" else ty
    if shift > 0:
        where = "left of" if orientation == "horizontal" else "above"
        raise UserError(f"the second camera sits {where} the first ({orientation} baseline {-shift:.4g} m); "
                         "this package's reference camera is the left (upper) one: swap the two cameras")
    return StereoRig(w, h, float(fx), float(fy), float(cx), float(cy), float(-shift), orientation)


def q_matrix(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """The disparity-to-depth matrix ``Q`` of a rectified pair, as ``cv2.stereoRectify`` builds it."""
    P1, P2 = np.asarray(P1, np.float64), np.asarray(P2, np.float64)
    axis = 0 if abs(P2[0, 3] / P2[0, 0]) >= abs(P2[1, 3] / P2[1, 1]) else 1
    t = P2[axis, 3] / P2[axis, axis]
    Q = np.zeros((4, 4))
    Q[0, 0] = Q[1, 1] = 1.0
    Q[0, 3], Q[1, 3], Q[2, 3] = -P1[0, 2], -P1[1, 2], P1[axis, axis]
    Q[3, 2] = -1.0 / t
    Q[3, 3] = (P1[axis, 2] - P2[axis, 2]) / t
    return Q


def _array(value, key: str, where: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{where}: calibration {key} is not a numeric array") from None
    if key in ("D1", "D2"):
        a = a.ravel()
        if a.size not in _DISTORTION_LENGTHS:
            raise UserError(f"{where}: calibration {key} must hold 4, 5, 8, 12 or 14 coefficients, got {a.size}")
    else:
        shape = _SHAPES[key]
        if a.size != math.prod(shape):
            raise UserError(f"{where}: calibration {key} must be {'x'.join(map(str, shape))}, got shape {a.shape}")
        a = a.reshape(shape)
    if not np.isfinite(a).all():
        raise UserError(f"{where}: calibration {key} holds non-finite values")
    return a


@dataclass(eq=False)  # arrays: compare their fields with numpy, not ==
class StereoCalibration:
    """A calibrated stereo camera: raw intrinsics, distortion and extrinsics, and their rectification.

    Attributes
    ----------
    K1, D1, K2, D2 : ndarray
        Camera matrices (3x3) and distortion coefficients (OpenCV order) of the first (reference)
        and second camera.
    R, T : ndarray
        Extrinsics, ``X_second = R @ X_first + T``; T in metres.
    image_size : (int, int)
        Width and height of the raw images (and of the rectified ones).
    R1, R2, P1, P2, Q : ndarray
        ``cv2.stereoRectify``'s rectifying rotations, rectified projections and disparity-to-depth
        matrix (see :meth:`from_raw`).
    """

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    image_size: tuple[int, int]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    _maps: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_raw(cls, K1, D1, K2, D2, R, T, image_size: tuple[int, int], alpha: float = 0.0) -> "StereoCalibration":
        """Rectify a raw calibration with ``cv2.stereoRectify`` (``CALIB_ZERO_DISPARITY``).

        Parameters
        ----------
        alpha : float
            OpenCV's free scaling: 0 keeps only valid pixels (no black border, a slightly narrower
            view), 1 keeps every source pixel (black corners), -1 OpenCV's default.
        """
        if not (alpha == -1 or 0.0 <= alpha <= 1.0):
            raise UserError(f"alpha must be -1 or in [0, 1], got {alpha}")
        where = "calibration"
        K1, D1, K2, D2, R, T = (_array(v, k, where) for v, k in zip((K1, D1, K2, D2, R, T),
                                                                   ("K1", "D1", "K2", "D2", "R", "T")))
        size = (int(image_size[0]), int(image_size[1]))
        R1, R2, P1, P2, Q, _roi1, _roi2 = cv2.stereoRectify(K1, D1, K2, D2, size, R, T.reshape(3, 1),
                                                           flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
        return cls(K1, D1, K2, D2, R, T, size, R1, R2, P1, P2, Q)

    @classmethod
    def from_rectification(cls, K1, D1, K2, D2, R1, R2, P1, P2, image_size: tuple[int, int]) -> "StereoCalibration":
        """A calibration from its rectification (as ROS camera_info files hold it).

        ``R`` and ``T`` follow from ``R1, R2`` and ``P2``, ``Q`` from ``P1, P2``.

        The rectified frames differ by ``t = P2[:, 3] / f`` (``P2 = K' [I | t]``), so
        ``X_second = R2^T (R1 X_first + t)``.
        """
        where = "calibration"
        K1, D1, K2, D2, R1, R2, P1, P2 = (_array(v, k, where) for v, k in zip(
            (K1, D1, K2, D2, R1, R2, P1, P2), ("K1", "D1", "K2", "D2", "R1", "R2", "P1", "P2")))
        t = np.array([P2[0, 3] / P2[0, 0], P2[1, 3] / P2[1, 1], P2[2, 3]])
        size = (int(image_size[0]), int(image_size[1]))
        return cls(K1, D1, K2, D2, R2.T @ R1, R2.T @ t, size, R1, R2, P1, P2, q_matrix(P1, P2))

    @classmethod
    def from_rig(cls, rig: StereoRig) -> "StereoCalibration":
        """The calibration of an ideal rectified rig (no distortion, identity rectification), exactly."""
        K, T = rig.K, -rig.second_camera_offset
        P1 = np.hstack([K, np.zeros((3, 1))])
        P2 = np.hstack([K, (K @ T).reshape(3, 1)])
        return cls.from_rectification(K, np.zeros(5), K, np.zeros(5), np.eye(3), np.eye(3), P1, P2,
                                      (rig.width, rig.height))

    def rectified_rig(self) -> StereoRig:
        """The rectified rig (intrinsics, baseline and orientation of the rectified pair)."""
        return rig_from_projections(self.P1, self.P2, self.image_size)

    # -- rectification ----------------------------------------------------------------------------
    def rectification_maps(self, map_type: int = cv2.CV_32FC1):
        """``cv2.initUndistortRectifyMap`` maps ``((map1x, map1y), (map2x, map2y))``, cached per type.

        ``cv2.CV_16SC2`` maps are about twice as fast to apply (live video); ``CV_32FC1`` are exact.
        """
        if map_type not in self._maps:
            self._maps[map_type] = tuple(
                cv2.initUndistortRectifyMap(K, D, Rr, P[:, :3], self.image_size, map_type)
                for K, D, Rr, P in ((self.K1, self.D1, self.R1, self.P1), (self.K2, self.D2, self.R2, self.P2)))
        return self._maps[map_type]

    def rectify(self, left: np.ndarray, right: np.ndarray, interpolation: int = cv2.INTER_LINEAR,
                map_type: int = cv2.CV_32FC1) -> tuple[np.ndarray, np.ndarray]:
        """Rectify a raw pair (first camera's image, second camera's image) of ``image_size``."""
        w, h = self.image_size
        for name, image in (("first", left), ("second", right)):
            if image.shape[:2] != (h, w):
                raise UserError(f"the {name} image is {image.shape[1]}x{image.shape[0]}, "
                                 f"the calibration is for {w}x{h}")
        (m1x, m1y), (m2x, m2y) = self.rectification_maps(map_type)
        return (cv2.remap(left, m1x, m1y, interpolation, borderMode=cv2.BORDER_CONSTANT),
                cv2.remap(right, m2x, m2y, interpolation, borderMode=cv2.BORDER_CONSTANT))

    def rectify_points(self, points: np.ndarray, camera: int) -> np.ndarray:
        """Raw pixel positions (N, 2) of camera 1 or 2 -> their positions (N, 2) in the rectified image."""
        if camera not in (1, 2):
            raise UserError(f"camera must be 1 or 2, got {camera}")
        K, D, Rr, P = ((self.K1, self.D1, self.R1, self.P1) if camera == 1 else (self.K2, self.D2, self.R2, self.P2))
        pts = np.asarray(points, np.float64).reshape(-1, 1, 2)
        # iterate to convergence: undistortPoints' default 5 iterations leave ~1e-3 px in strong corners
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        return cv2.undistortPointsIter(pts, K, D, Rr, P, criteria).reshape(-1, 2)

    # -- plain data -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able form: every matrix as nested lists of floats (no ``-0.0``) and ``image_size`` as two ints."""
        d = {k: (np.asarray(getattr(self, k), np.float64) + 0.0).tolist()  # + 0.0: no "-0.0"
             for k in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q")}
        d["image_size"] = [int(self.image_size[0]), int(self.image_size[1])]
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "calibration") -> "StereoCalibration":
        """Inverse of :meth:`to_dict`; errors name ``where`` and the offending key."""
        if not isinstance(d, dict):
            raise UserError(f"{where}: calibration must be a JSON object")
        keys = ("image_size", "K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q")
        missing = [k for k in keys if k not in d]
        if missing:
            raise UserError(f"{where}: calibration lacks key(s) {', '.join(missing)}")
        size = d["image_size"]
        if (not isinstance(size, (list, tuple)) or len(size) != 2
                or not all(isinstance(v, int) and v > 0 for v in size)):
            raise UserError(f"{where}: calibration image_size must be [width, height], got {size!r}")
        arrays = {k: _array(d[k], k, where) for k in keys[1:]}
        return cls(image_size=(size[0], size[1]), **arrays)


# ------------------------------------------------------------------------------------------ files


def _same_rig(a: StereoRig, b: StereoRig) -> bool:
    if (a.width, a.height, a.orientation) != (b.width, b.height, b.orientation):
        return False
    va = np.array([a.fx, a.fy, a.cx, a.cy, a.baseline])
    vb = np.array([b.fx, b.fy, b.cx, b.cy, b.baseline])
    return bool(np.allclose(va, vb, rtol=_AGREEMENT, atol=_AGREEMENT))


def save_rig(path: str | Path, rig: StereoRig, calibration: StereoCalibration | None = None,
             resize=None) -> Path:
    """Write a rig file (atomically); returns its path.

    ``resize`` (a :class:`~stereohead.camera.resize.PairResize`) records how this rig's
    images are made from a larger rectified rig's (``stereohead rig resize``).

    Raises
    ------
    ValueError
        When ``calibration`` is given and its rectification is not ``rig``.
    """
    path = Path(path)
    if not isinstance(rig, StereoRig):
        raise TypeError(f"rig must be a StereoRig, got {type(rig).__name__}")
    doc = {"format": FORMAT, "version": FORMAT_VERSION, "rectified": rig.to_dict()}
    if calibration is not None:
        if not _same_rig(rig, calibration.rectified_rig()):
            raise UserError(f"the rig {rig} is not the calibration's rectified rig {calibration.rectified_rig()}")
        doc["calibration"] = calibration.to_dict()
    if resize is not None:
        if calibration is not None:
            raise UserError("a resized rig has no calibration of its own: its images come from the large rig's")
        if tuple(resize.size) != (rig.width, rig.height):
            raise UserError(f"the resize makes {resize.size[0]}x{resize.size[1]} images, the rig is "
                             f"{rig.width}x{rig.height}")
        doc["resize"] = resize.to_dict()
    if not path.parent.is_dir():
        raise InputNotFoundError(f"folder {path.parent} does not exist")
    atomic_write(path, (json.dumps(doc, indent=1) + "\n").encode(), prefix=f".{path.name}.")
    return path


def read_rig_document(path: str | Path) -> tuple[dict, Path]:
    """The checked JSON document of a rig file and its path (the entries beside the rig)."""
    return _read(path)


def _read(path: str | Path) -> tuple[dict, Path]:
    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"rig file {path} does not exist")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"rig file {path} is not JSON ({exc}); convert other formats with "
                         "`stereohead rig convert`") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else None
        raise UserError(f"{path} is not a stereohead rig file (format {found!r}, expected {FORMAT!r}); "
                         "convert other formats with `stereohead rig convert`")
    version = doc.get("version")
    if version != FORMAT_VERSION:
        raise UserError(f"rig file {path} has version {version!r}; this stereohead reads version {FORMAT_VERSION}")
    if "rectified" not in doc:
        raise UserError(f"rig file {path} lacks the key 'rectified'")
    return doc, path


def _rig_of(doc: dict, path: Path) -> StereoRig:
    r = doc["rectified"]
    keys = ("width", "height", "fx", "fy", "cx", "cy", "baseline", "orientation")
    missing = [k for k in keys if not isinstance(r, dict) or k not in r]
    if missing:
        raise UserError(f"rig file {path}: 'rectified' lacks key(s) {', '.join(missing)}")
    try:
        return StereoRig.from_dict(r)
    except (TypeError, ValueError) as exc:
        raise UserError(f"rig file {path}: {exc}") from None


def load_rig(path: str | Path) -> StereoRig:
    """The rectified rig of a rig file (checked against its calibration, when it has one)."""
    doc, path = _read(path)
    rig = _rig_of(doc, path)
    if doc.get("calibration") is not None:
        rect = StereoCalibration.from_dict(doc["calibration"], where=f"rig file {path}").rectified_rig()
        if not _same_rig(rig, rect):
            raise UserError(f"rig file {path}: 'rectified' {rig} disagrees with the calibration's P1/P2 {rect}")
    return rig


def load_calibration(path: str | Path) -> StereoCalibration | None:
    """The calibration of a rig file; None for a rig whose images come rectified."""
    doc, path = _read(path)
    if doc.get("calibration") is None:
        _rig_of(doc, path)
        return None
    load_rig(path)  # the same checks, one place
    return StereoCalibration.from_dict(doc["calibration"], where=f"rig file {path}")

