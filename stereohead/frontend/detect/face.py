"""Frontal faces as a second cue for the disparity detector (robot side).

OpenCV's Viola-Jones frontal-face cascade (shipped with opencv-python) is trained on photographs
of real faces: where a real face's smooth skin leaves the disparity with little more than its
outline, and no disparity mass holds the head, the cascade still sees the face. Each face is
checked at its stereo depth as the disparity heads are: its real size must fit a face, its
distance the band given; the head box is the face box widened as heads are on renders
(:data:`HEAD_FROM_FACE`). The cascade looks only at face sizes the band allows, on an image
scaled so that the smallest of them spans a few cascade windows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stereohead.frontend.detect.base import HeadSizeModel, central_disparity, clip_box, head_distance, in_band
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["FaceCue", "FaceHead", "HAAR_FACE_MODEL", "HEAD_FROM_FACE"]

#: Viola-Jones boxes (brows to mouth) of a real face, metres.
HAAR_FACE_MODEL = HeadSizeModel(width_mean=0.14, width_std=0.03, height_mean=0.14, height_std=0.03)
#: The cascade's smallest window, pixels.
_WINDOW = 24
#: A head box (hair and ears, as rendered heads' boxes) from the cascade's face box (brows to mouth):
#: width and height in face-box widths, and the offset of its centre from the face box's centre
#: (right, down) in face-box widths; medians over the faces the cascade finds on renders of
#: training people (docs/benchmarks.md, real stereo recordings).
HEAD_FROM_FACE = (1.24, 1.40, 0.03, -0.03)


@dataclass(frozen=True)
class FaceHead:
    """A frontal face at a plausible stereo depth, and the head box it implies.

    Attributes
    ----------
    face : (4,) int32
        The cascade's box, ``x0, y0, x1, y1`` (exclusive ends), left image.
    box : (4,) int32
        The head box it implies (hair and ears, as the disparity detector's boxes).
    depth : float
        Median depth of the central half of the face box, metres.
    size_sigma : float
        Mahalanobis distance of the face's real size from :data:`HAAR_FACE_MODEL`.
    """

    face: np.ndarray
    box: np.ndarray
    depth: float
    size_sigma: float


class FaceCue:
    """Frontal faces in the left image, at their stereo depth, as head boxes.

    Parameters
    ----------
    rig : StereoRig
    face_model : HeadSizeModel
        Real size of a cascade face box.
    max_size_sigma : float
        Faces whose real size lies further from ``face_model`` (Mahalanobis) are dropped.
    max_depth : float
        Farthest face looked for without a band, metres.
    min_neighbours : int
        The cascade's ``minNeighbors``: overlapping detections a face needs.
    """

    _cascades: dict = {}

    def __init__(self, rig: StereoRig, face_model: HeadSizeModel = HAAR_FACE_MODEL, max_size_sigma: float = 3.0,
                 max_depth: float = 5.0, min_neighbours: int = 4):
        self.rig, self.face_model = rig, face_model
        self.max_size_sigma, self.max_depth = float(max_size_sigma), float(max_depth)
        self.min_neighbours = int(min_neighbours)
        path = cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
        if path not in FaceCue._cascades:
            cascade = cv2.CascadeClassifier(path)
            if cascade.empty():
                raise ValueError(f"cannot load OpenCV's frontal-face cascade {path!r}")
            FaceCue._cascades[path] = cascade
        self._cascade = FaceCue._cascades[path]

    def faces(self, left: np.ndarray, dmap: DisparityMap, band: tuple[float, float] | None) -> list[FaceHead]:
        """The faces in ``left`` (uint8 gray or RGB) of a face's size at their depth, in ``band``; nearest first."""
        rig, model = self.rig, self.face_model
        near, far = (band[0], band[1]) if band is not None else (0.3, self.max_depth)
        sig = self.max_size_sigma
        # face sizes (pixels) the band allows (from two standard deviations small), and the scale
        # at which the smallest spans the cascade's window (never enlarged: the cascade cannot see
        # a face smaller than its window)
        smallest = rig.fx * max(model.width_mean - 2.0 * model.width_std, 0.02) / far
        largest = rig.fx * (model.width_mean + sig * model.width_std) / max(near - 0.25, 0.1)
        scale = min(1.0, _WINDOW / max(smallest, 1.0))
        gray = left if left.ndim == 2 else cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
        if scale < 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        lo_px = max(_WINDOW, int(smallest * scale * 0.8))
        hi_px = max(lo_px + 1, int(math.ceil(largest * scale)))
        if lo_px >= min(gray.shape):
            return []
        found = self._cascade.detectMultiScale(gray, scaleFactor=1.2, minNeighbors=self.min_neighbours,
                                               minSize=(lo_px, lo_px), maxSize=(hi_px, hi_px))
        heads = []
        for x, y, w, h in np.asarray(found, dtype=np.float64).reshape(-1, 4) / scale:
            face = clip_box(x, y, x + w, y + h, rig.width, rig.height)
            disparity, matched = central_disparity(dmap, face)
            if matched < 0.2:
                continue
            depth = rig.disparity_to_depth(disparity)
            if not math.isfinite(depth) or not in_band(head_distance(depth, face, rig), band):
                continue
            size_sigma = model.distance(w * depth / rig.fx, h * depth / rig.fy)
            if size_sigma > sig:
                continue
            heads.append(FaceHead(face, self.head_box(x, y, w, h), float(depth), float(size_sigma)))
        return sorted(heads, key=lambda f: f.depth)

    def head_box(self, x: float, y: float, w: float, h: float) -> np.ndarray:
        """The head box of a cascade face box ``x, y, w, h``: :data:`HEAD_FROM_FACE` of it."""
        width, height, dx, dy = HEAD_FROM_FACE
        cx, cy = x + w / 2.0 + dx * w, y + h / 2.0 + dy * w
        return clip_box(cx - width * w / 2.0, cy - height * w / 2.0, cx + width * w / 2.0, cy + height * w / 2.0,
                        self.rig.width, self.rig.height)
