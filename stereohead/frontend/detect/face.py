"""Faces as a second cue for the disparity detector (robot side).

Where a real face's smooth skin leaves the disparity with little more than its outline, and
no disparity mass holds the head, a face detector trained on photographs of real faces
still sees the face. Two are offered (:data:`FACE_FINDERS`), by default the first and, where it
gives no head, the second (``"blazeface+haar"``):

``blazeface``
    MediaPipe's BlazeFace, full-range model (:mod:`stereohead.frontend.detect.blazeface`),
    run on the whole frame: it finds turned, bearded and half-hidden faces, but not faces
    much under a tenth of the frame's width (the frame is looked at at 192x192).
``haar``
    OpenCV's Viola-Jones frontal-face cascade (shipped with opencv-python), which looks
    only at the face sizes the band allows, on an image scaled so that the smallest of
    them spans a few cascade windows.

Each face is checked at its stereo depth as the disparity heads are: its real size must
fit a face of its detector (:data:`HAAR_FACE_MODEL`, :data:`BLAZEFACE_FACE_MODEL`), its
distance the band given, and it must be wholly in view. The head box of a BlazeFace face is
measured on the disparity (:func:`head_extent`: the run of columns and rows about the face at
its depth, hair and ears included), as the disparity detector measures a head; where it cannot
be, the head box is the one the face implies (:data:`HEAD_FROM_BLAZEFACE`, measured on real
heads; ``unmeasured=False`` drops the face instead). A cascade face's head box is its box widened as
heads are on renders (:data:`HEAD_FROM_FACE`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stereohead.frontend.detect.base import (
    HeadDetection,
    HeadSizeModel,
    central_disparity,
    clip_box,
    head_distance,
    in_band,
)
from stereohead.frontend.detect.candidate import matched_region
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["FaceCue", "FaceHead", "face_detection", "FACE_FINDERS", "DEFAULT_FACE_FINDER", "HAAR_FACE_MODEL",
           "HEAD_FROM_FACE", "BLAZEFACE_FACE_MODEL", "HEAD_FROM_BLAZEFACE", "BOX_BELOW_FACE", "head_extent"]

#: The face detectors a :class:`FaceCue` can use; "a+b" asks b where a gives no head.
FACE_FINDERS = ("blazeface", "haar", "blazeface+haar")
#: The one it uses unless told (docs/benchmarks.md, "The face cue": BlazeFace finds the real faces the
#: cascade misses, and the cascade some rendered ones BlazeFace misses).
DEFAULT_FACE_FINDER = "blazeface+haar"
#: Viola-Jones boxes (brows to mouth) of a real face, metres.
HAAR_FACE_MODEL = HeadSizeModel(width_mean=0.14, width_std=0.03, height_mean=0.14, height_std=0.03)
#: The cascade's smallest window, pixels.
_WINDOW = 24
#: A head box (hair and ears, as rendered heads' boxes) from the cascade's face box (brows to mouth):
#: width and height in face-box widths, and the offset of its centre from the face box's centre
#: (right, down) in face-box widths; medians over the faces the cascade finds on renders of
#: training people (docs/benchmarks.md, real stereo recordings).
HEAD_FROM_FACE = (1.24, 1.40, 0.03, -0.03)
#: BlazeFace boxes (brows to chin, cheek to cheek, square) of rendered faces of training people, metres.
BLAZEFACE_FACE_MODEL = HeadSizeModel(width_mean=0.152, width_std=0.029, height_mean=0.152, height_std=0.029)
#: A head box from a BlazeFace box: width and height in face-box widths; the offset of its centre
#: from the face box's centre, down, in face-box widths; and sideways, ``a * nose + b`` face-box
#: widths with ``nose`` the nose tip's offset from the face box's centre (the head reaches behind
#: a turned face): ``(width, height, down, a, b)``, fitted on the hand-drawn whole heads of the first
#: four real recordings that BlazeFace finds a face on (``benchmarks/real/face_head.py``;
#: docs/benchmarks.md, seven more recordings): the head a rendered face implies is wider than a real
#: one's, and a rendered head's own disparity gives its box about the face.
HEAD_FROM_BLAZEFACE = (1.085, 1.643, -0.176, -2.061, -0.118)
#: A rendered head's box ends this many BlazeFace box widths below the face box's bottom (the chin):
#: median over the faces it finds on renders of training people.
BOX_BELOW_FACE = 0.28
#: Each face detector's real face size.
FACE_MODELS = {"blazeface": BLAZEFACE_FACE_MODEL, "haar": HAAR_FACE_MODEL}


def _run_about(on: np.ndarray, centre: int, gap: int) -> tuple[int, int] | None:
    """The run of True in ``on`` (gaps of up to ``gap`` bridged) that holds index ``centre``: (start, end)."""
    idx = np.flatnonzero(on)
    if idx.size == 0:
        return None
    for part in np.split(idx, np.flatnonzero(np.diff(idx) > gap + 1) + 1):
        if part[0] - gap <= centre <= part[-1] + gap:
            return int(part[0]), int(part[-1]) + 1
    return None


def head_extent(dmap: DisparityMap, face, depth: float, rig: StereoRig, tolerance: float = 0.16,
                share: float = 0.3, above: float = 1.0, side: float = 0.5, below: float = BOX_BELOW_FACE,
                min_cover: float = 0.6) -> np.ndarray | None:
    """The head box about a BlazeFace ``face`` box (its bottom at the chin) ``depth`` m away, measured on the disparity.

    The head's pixels are those within ``tolerance`` (relative) of the face's disparity, in a
    region ``side`` face widths beside the face and ``above`` face widths over it, down to the
    chin. Its columns are the run, about the face's centre, of the columns where at least
    ``share`` of the face's rows are head pixels (a board or a hand beside the head, at its
    depth but apart from it, is left out); its top is the first row of the run, about the
    face's centre, of rows where at least ``share`` of those columns are; its bottom the chin
    plus ``below`` face widths, where a rendered head's box ends. None where the measured columns
    hold less than ``min_cover`` of the face's or the box is shorter than one face width: too few
    matches to tell, or a thing at the face's depth beside it (a board held up) joined to it.

    Returns
    -------
    (4,) int32 or None
        ``x0, y0, x1, y1`` (exclusive ends), clipped to the image.
    """
    fx0, fy0, fx1, fy1 = (float(v) for v in np.asarray(face).reshape(4))
    fw = fx1 - fx0
    height, width = dmap.disparity.shape
    x0, x1 = int(max(0.0, fx0 - side * fw)), int(min(width, fx1 + side * fw))
    y0, y1 = int(max(0.0, fy0 - above * fw)), int(min(height, fy1))
    if fw <= 0 or x1 - x0 < 2 or y1 - y0 < 2 or not (depth > 0):
        return None
    face_d = rig.disparity_focal * rig.baseline / depth
    with np.errstate(invalid="ignore"):
        head = np.abs(dmap.disparity[y0:y1, x0:x1] - face_d) <= tolerance * face_d  # NaN: False
    gap = max(1, int(0.1 * fw))
    face_rows = head[max(int(fy0) - y0, 0):]
    columns = _run_about(face_rows.mean(axis=0) >= share, int(0.5 * (fx0 + fx1)) - x0, gap)
    if columns is None:
        return None
    c0, c1 = columns
    rows = _run_about(head[:, c0:c1].mean(axis=1) >= share, int(0.5 * (fy0 + fy1)) - y0, gap)
    top = y0 + rows[0] if rows is not None else fy0
    covered = min(x0 + c1, fx1) - max(x0 + c0, fx0)
    if covered < min_cover * fw or fy1 - top < fw:
        return None
    return clip_box(x0 + c0, top, x0 + c1, fy1 + below * fw, width, height)


@dataclass(frozen=True)
class FaceHead:
    """A face at a plausible stereo depth, and its head box.

    Attributes
    ----------
    face : (4,) int32
        The face detector's box, ``x0, y0, x1, y1`` (exclusive ends), left image.
    box : (4,) int32
        The head box (hair and ears, as the disparity detector's boxes): measured about the face
        or implied by it (see :class:`FaceCue`).
    depth : float
        Median depth of the central half of the face box, metres.
    size_sigma : float
        Mahalanobis distance of the face's real size from its finder's face model.
    """

    face: np.ndarray
    box: np.ndarray
    depth: float
    size_sigma: float


def face_detection(face: FaceHead, dmap: DisparityMap, rig: StereoRig, jump: float, method: str) -> HeadDetection:
    """A face cue's head as a detection of ``method``: its box, and its mask.

    The mask is the box's pixels at the face's depth, give or take ``2 * jump`` (relative), as a
    disparity mass's pixels are.
    """
    x0, y0, x1, y1 = (int(v) for v in face.box)
    head_d = rig.disparity_focal * rig.baseline / face.depth
    mask = np.zeros(dmap.disparity.shape, bool)
    with np.errstate(invalid="ignore"):
        mask[y0:y1, x0:x1] = np.abs(dmap.disparity[y0:y1, x0:x1] - head_d) <= 2.0 * jump * head_d
    return HeadDetection(True, face.box, mask, face.depth, -face.size_sigma, method)


class FaceCue:
    """Faces in the left image, at their stereo depth and wholly in view, as head boxes.

    Parameters
    ----------
    rig : StereoRig
    finder : str
        The face detector (:data:`FACE_FINDERS`); ``"blazeface+haar"`` asks the cascade where
        BlazeFace gives no head.
    max_size_sigma : float
        Faces whose real size lies further from their detector's face model
        (:data:`BLAZEFACE_FACE_MODEL`, :data:`HAAR_FACE_MODEL`; Mahalanobis) are dropped.
    max_depth : float
        Farthest face looked for without a band, metres.
    min_neighbours : int
        The cascade's ``minNeighbors``: overlapping detections a face needs.
    unmeasured : bool
        BlazeFace's faces: where the disparity cannot measure the head about a face
        (:func:`head_extent`), take the head box the face implies (:data:`HEAD_FROM_BLAZEFACE`;
        the default); False drops the face.
    """

    _cascades: dict = {}

    def __init__(self, rig: StereoRig, finder: str = DEFAULT_FACE_FINDER, max_size_sigma: float = 3.0,
                 max_depth: float = 5.0, min_neighbours: int = 4, unmeasured: bool = True):
        if finder not in FACE_FINDERS:
            raise ValueError(f"finder must be one of {FACE_FINDERS}, not {finder!r}")
        self.rig, self.finder, self._order = rig, finder, tuple(finder.split("+"))
        self.max_size_sigma, self.max_depth = float(max_size_sigma), float(max_depth)
        self.min_neighbours, self.unmeasured = int(min_neighbours), bool(unmeasured)
        self._cascade = self._blazeface = None
        if "blazeface" in self._order:
            from stereohead.frontend.detect.blazeface import BlazeFace

            self._blazeface = BlazeFace()
        if "haar" in self._order:
            path = cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
            if path not in FaceCue._cascades:
                cascade = cv2.CascadeClassifier(path)
                if cascade.empty():
                    raise ValueError(f"cannot load OpenCV's frontal-face cascade {path!r}")
                FaceCue._cascades[path] = cascade
            self._cascade = FaceCue._cascades[path]

    @property
    def finders(self) -> tuple[str, ...]:
        """The face detectors it asks, in order (``finder`` split at "+")."""
        return self._order

    def faces(self, left: np.ndarray, dmap: DisparityMap, band: tuple[float, float] | None,
              finders: tuple[str, ...] | None = None) -> list[FaceHead]:
        """The faces in ``left`` (uint8 gray or RGB) of a face's size at their depth, in ``band``; nearest first.

        A face whose box or head box touches the left, top or right edge of what the matcher
        covers may go on beyond it (cut by the border), as a mass's head may, and is left out.
        ``finders``: only those of this cue's face detectors, in its order (default: all).
        """
        region = None  # what the matcher covers, measured once and only when a face needs it
        for name in self._order:
            if finders is not None and name not in finders:
                continue
            heads = [h for face, head in self._found(name, left, band)
                     if (h := self._at_depth(name, face, head, dmap, band)) is not None]
            if heads:
                rx0, ry0, rx1, _ = region = region or matched_region(dmap.valid)
                heads = [h for h in heads if min(h.box[0], h.face[0]) > rx0 and min(h.box[1], h.face[1]) > ry0
                         and max(h.box[2], h.face[2]) < rx1]
            if heads:
                return sorted(heads, key=lambda f: f.depth)
        return []

    def _at_depth(self, name: str, face: np.ndarray, head: np.ndarray, dmap: DisparityMap,
                  band: tuple[float, float] | None) -> FaceHead | None:
        """``face`` (of finder ``name``) checked at its stereo depth, its head measured where it can be; or None."""
        rig = self.rig
        disparity, matched = central_disparity(dmap, face)
        if matched < 0.2:
            return None
        depth = rig.disparity_to_depth(disparity)
        if not math.isfinite(depth) or not in_band(head_distance(depth, face, rig), band):
            return None
        w, h = float(face[2] - face[0]), float(face[3] - face[1])
        size_sigma = FACE_MODELS[name].distance(w * depth / rig.fx, h * depth / rig.fy)
        if size_sigma > self.max_size_sigma:
            return None
        if name == "blazeface":
            measured = head_extent(dmap, face, depth, rig)
            if measured is None and not self.unmeasured:
                return None
            head = head if measured is None else measured
        return FaceHead(face, head, float(depth), float(size_sigma))

    def _found(self, name: str, left: np.ndarray, band: tuple[float, float] | None
               ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Finder ``name``'s faces, each as (face box, head box), (4,) int32 each, clipped to the image."""
        if name == "blazeface":
            found = []
            for face in self._blazeface(left):
                x0, y0, x1, y1 = face.box
                box = clip_box(x0, y0, x1, y1, self.rig.width, self.rig.height)
                if box[2] - box[0] >= 2 and box[3] - box[1] >= 2:
                    found.append((box, self.blazeface_head_box(face.box, face.keypoints[2])))
            return found
        return [(clip_box(x, y, x + w, y + h, self.rig.width, self.rig.height), self.head_box(x, y, w, h))
                for x, y, w, h in self._cascade_faces(left, band)]

    def _cascade_faces(self, left: np.ndarray, band: tuple[float, float] | None) -> np.ndarray:
        """The cascade's faces ``(x, y, w, h)`` of full-size pixels, (N, 4) float."""
        rig, model = self.rig, HAAR_FACE_MODEL
        near, far = (band[0], band[1]) if band is not None else (0.3, self.max_depth)
        # face sizes (pixels) the band allows (from two standard deviations small), and the scale
        # at which the smallest spans the cascade's window (never enlarged: the cascade cannot see
        # a face smaller than its window)
        smallest = rig.fx * max(model.width_mean - 2.0 * model.width_std, 0.02) / far
        largest = rig.fx * (model.width_mean + self.max_size_sigma * model.width_std) / max(near - 0.25, 0.1)
        scale = min(1.0, _WINDOW / max(smallest, 1.0))
        gray = left if left.ndim == 2 else cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
        if scale < 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        lo_px = max(_WINDOW, int(smallest * scale * 0.8))
        hi_px = max(lo_px + 1, int(math.ceil(largest * scale)))
        if lo_px >= min(gray.shape):
            return np.zeros((0, 4))
        found = self._cascade.detectMultiScale(gray, scaleFactor=1.2, minNeighbors=self.min_neighbours,
                                               minSize=(lo_px, lo_px), maxSize=(hi_px, hi_px))
        return np.asarray(found, dtype=np.float64).reshape(-1, 4) / scale

    def head_box(self, x: float, y: float, w: float, h: float) -> np.ndarray:
        """The head box of a cascade face box ``x, y, w, h``: :data:`HEAD_FROM_FACE` of it."""
        width, height, dx, dy = HEAD_FROM_FACE
        cx, cy = x + w / 2.0 + dx * w, y + h / 2.0 + dy * w
        return clip_box(cx - width * w / 2.0, cy - height * w / 2.0, cx + width * w / 2.0, cy + height * w / 2.0,
                        self.rig.width, self.rig.height)

    def blazeface_head_box(self, box, nose) -> np.ndarray:
        """The head box of a BlazeFace box ``x0, y0, x1, y1`` and nose tip ``(x, y)``: :data:`HEAD_FROM_BLAZEFACE`."""
        width, height, down, a, b = HEAD_FROM_BLAZEFACE
        x0, y0, x1, y1 = (float(v) for v in box)
        w = x1 - x0
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        hx = cx + (a * (float(nose[0]) - cx) / max(w, 1e-6) + b) * w
        hy = cy + down * w
        return clip_box(hx - width * w / 2.0, hy - height * w / 2.0, hx + width * w / 2.0, hy + height * w / 2.0,
                        self.rig.width, self.rig.height)
