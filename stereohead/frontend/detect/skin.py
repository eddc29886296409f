"""Head detection from an adaptive skin colour model and stereo depth (Seemann, Nickel and Stiefelhagen, section 2.1.1).

A skin colour model, the ratio of a skin histogram H+ to a non-skin histogram
H-, is initialised without a manual step from a Viola-Jones frontal face and
adapted over the sequence. Skin blobs from morphological filtering are
compared, at their stereo depth, with a face-size model of Gaussians; the head
box is the expected head size at the depth of the best blob, placed on it.
Robot side: never sees ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from stereohead.frontend.detect.base import (
    HeadDetection,
    HeadSizeModel,
    box_iou,
    central_disparity,
    check_inputs,
    clip_box,
    median,
)
from stereohead.frontend.detect.face import HAAR_FACE_MODEL
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["SkinColourModel", "SkinBlob", "SkinHeadDetector", "FACE_BLOB_MODEL", "HAAR_FACE_MODEL"]


def _chroma_index(image: np.ndarray, bins: int, min_intensity: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat 2-D histogram bin of each pixel's rg chromaticity, and which pixels are bright enough to have one."""
    rgb = image.astype(np.float32)
    total = rgb.sum(axis=2)
    bright = total >= 3.0 * min_intensity
    scale = np.float32(bins) / np.maximum(total, 1.0)
    r = np.minimum((rgb[..., 0] * scale).astype(np.int32), bins - 1)
    g = np.minimum((rgb[..., 1] * scale).astype(np.int32), bins - 1)
    return r * bins + g, bright


def _normalised_histogram(index: np.ndarray, selected: np.ndarray, bins: int) -> np.ndarray:
    counts = np.bincount(index[selected], minlength=bins * bins).astype(np.float64)
    total = counts.sum()
    return (counts / total if total > 0 else counts).reshape(bins, bins)


@dataclass
class SkinColourModel:
    """Skin colour as the ratio of a skin to a non-skin colour histogram (paper 1, section 2.1.1).

    Colour space: rg chromaticity ``r = R / (R + G + B)``, ``g = G / (R + G + B)``,
    which drops the brightness that shading and exposure change; each axis in
    [0, 1] is cut into ``bins`` bins. Pixels darker than ``min_intensity`` (mean of
    R, G, B on 0-255) have no reliable chroma and are neither counted nor classified.

    Attributes
    ----------
    skin : (bins, bins) float64
        H+, the normalised histogram (sums to 1) of skin pixels; axis 0 is r, axis 1 is g.
    background : (bins, bins) float64
        H-, the normalised histogram of the rest of the image.
    bins : int
    min_intensity : float
    """

    skin: np.ndarray
    background: np.ndarray
    bins: int = 32
    min_intensity: float = 20.0
    _lookup: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        shape = (self.bins, self.bins)
        self.skin = np.asarray(self.skin, dtype=np.float64)
        self.background = np.asarray(self.background, dtype=np.float64)
        if self.skin.shape != shape or self.background.shape != shape:
            raise ValueError(f"skin {self.skin.shape} and background {self.background.shape} histograms "
                             f"must both be {shape} for bins={self.bins}")
        if (self.skin < 0).any() or (self.background < 0).any() or self.skin.sum() <= 0:
            raise ValueError("histograms must be non-negative and the skin histogram non-empty")
        # P(skin | colour) for equal priors: H+ / (H+ + H-); 0 for colours never seen.
        total = self.skin + self.background
        with np.errstate(invalid="ignore", divide="ignore"):
            lookup = np.where(total > 0, self.skin / total, 0.0)
        self._lookup = np.append(lookup.ravel(), 0.0).astype(np.float32)  # last entry: too dark

    @staticmethod
    def _check_image(image: np.ndarray) -> None:
        if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
                and image.shape[2] == 3):
            raise ValueError(f"skin colour needs an (H, W, 3) uint8 RGB image, got "
                             f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', type(image).__name__)}")

    @classmethod
    def from_masks(cls, image: np.ndarray, skin_mask: np.ndarray, background_mask: np.ndarray, *,
                   bins: int = 32, min_intensity: float = 20.0) -> "SkinColourModel":
        """Model from explicit skin and background pixel masks of ``image``."""
        cls._check_image(image)
        if bins < 2:
            raise ValueError(f"bins must be at least 2, not {bins!r}")
        index, bright = _chroma_index(image, bins, min_intensity)
        for name, m in (("skin", skin_mask), ("background", background_mask)):
            if np.shape(m) != image.shape[:2]:
                raise ValueError(f"{name} mask {np.shape(m)} does not fit the image {image.shape[:2]}")
        skin_sel = np.asarray(skin_mask, bool) & bright
        if not skin_sel.any():
            raise ValueError("the skin region has no pixel bright enough to have a colour")
        return cls(_normalised_histogram(index, skin_sel, bins),
                   _normalised_histogram(index, np.asarray(background_mask, bool) & bright, bins),
                   bins, min_intensity)

    @classmethod
    def from_face(cls, image: np.ndarray, face_box, *, bins: int = 32,
                  min_intensity: float = 20.0) -> "SkinColourModel":
        """Model initialised from a frontal face box (e.g. Viola-Jones), no manual step.

        H+ comes from the ellipse inscribed in the central part of the box (60 %
        of its width, 80 % of its height: cheeks, nose, forehead; not the hair or
        background in its corners); H- from everything outside the box grown to
        twice its size (which holds hair, ears and neck).
        """
        cls._check_image(image)
        x0, y0, x1, y1 = (float(v) for v in np.asarray(face_box).reshape(4))
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"face box {[x0, y0, x1, y1]} is empty")
        rows, cols = image.shape[:2]
        yy, xx = np.mgrid[0:rows, 0:cols]
        cx, cy = (x0 + x1 - 1) / 2.0, (y0 + y1 - 1) / 2.0
        ax, ay = 0.3 * (x1 - x0), 0.4 * (y1 - y0)
        skin = ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 <= 1.0
        w, h = x1 - x0, y1 - y0
        near = (xx >= x0 - w / 2) & (xx < x1 + w / 2) & (yy >= y0 - h / 2) & (yy < y1 + h / 2)
        return cls.from_masks(image, skin, ~near, bins=bins, min_intensity=min_intensity)

    def probability(self, image: np.ndarray) -> np.ndarray:
        """(H, W) float32 skin probability ``H+ / (H+ + H-)`` of each pixel's colour; 0 for dark pixels."""
        self._check_image(image)
        index, bright = _chroma_index(image, self.bins, self.min_intensity)
        index[~bright] = self.bins * self.bins
        return self._lookup[index]

    def updated(self, image: np.ndarray, mask: np.ndarray, rate: float,
                background: np.ndarray | None = None) -> "SkinColourModel":
        """A new model, each histogram blended ``(1 - rate) * old + rate * new``.

        Parameters
        ----------
        image : (H, W, 3) uint8
        mask : (H, W) bool
            Skin pixels of this frame (the detected face blob).
        rate : float
            Adaptation rate in [0, 1]: 0 keeps the model, 1 replaces it.
        background : (H, W) bool, optional
            Non-skin pixels; default ``~mask``.

        A histogram that has no pixel in this frame keeps its old value.
        """
        if not (0.0 <= rate <= 1.0):
            raise ValueError(f"adaptation rate must lie in [0, 1], not {rate!r}")
        self._check_image(image)
        mask = np.asarray(mask, bool)
        if mask.shape != image.shape[:2]:
            raise ValueError(f"skin mask {mask.shape} does not fit the image {image.shape[:2]}")
        background = ~mask if background is None else np.asarray(background, bool)
        index, bright = _chroma_index(image, self.bins, self.min_intensity)
        blended = []
        for old, selected in ((self.skin, mask & bright), (self.background, background & bright)):
            new = _normalised_histogram(index, selected, self.bins)
            blended.append(old if new.sum() == 0 else (1.0 - rate) * old + rate * new)
        return SkinColourModel(blended[0], blended[1], self.bins, self.min_intensity)


#: Skin blobs (face with neck and ears, at times blond hair) measured like head boxes, metres:
#: median and quartile spread of the blobs on Viola-Jones-initialised benchmark frames.
FACE_BLOB_MODEL = HeadSizeModel(width_mean=0.19, width_std=0.065, height_mean=0.28, height_std=0.09)


@dataclass(frozen=True)
class SkinBlob:
    """One skin-coloured blob at a consistent stereo depth.

    Attributes
    ----------
    box : (4,) int32
        Bounding box of the depth-consistent blob pixels, ``x0, y0, x1, y1`` (exclusive).
    depth : float
        Median depth, metres.
    log_likelihood : float
        Of the box's real-world size under the blob (face) size model.
    size_sigma : float
        Mahalanobis distance of that size from the model's mean.
    probability : float
        Mean skin probability of the blob's pixels.
    pixels : (N, 2) intp
        Row, column of the depth-consistent blob pixels.
    """

    box: np.ndarray
    depth: float
    log_likelihood: float
    size_sigma: float
    probability: float
    pixels: np.ndarray


class SkinHeadDetector:
    """Head detection from an adaptive skin colour model and stereo depth (paper 1, section 2.1.1).

    Per frame: skin probability of every pixel -> skin mask (threshold) ->
    morphological filtering -> blobs, each cut to the pixels within
    ``depth_tolerance`` of its median stereo depth -> the blob whose real-world
    size best fits the face-blob model -> the head box: the head-size model's
    mean size at the blob's depth, centred on the blob, its top ``hair_share``
    of a head above the blob. The colour model is initialised from a
    Viola-Jones frontal face (only while there is no model: the cascade is
    slow) and adapted to every detection.

    Parameters
    ----------
    rig : StereoRig
    size_model : HeadSizeModel
        Real-world head box size; the box placed on the skin blob has its mean size.
    adaptation : float
        Rate at which the colour model follows each detection (0: never).
    blob_model : HeadSizeModel
        Real-world size of a skin (face) blob, for choosing the blob.
    face_model : HeadSizeModel
        Real-world size of a Viola-Jones face box, for rejecting implausible faces.
    max_size_sigma : float
        Blobs and faces further than this (Mahalanobis) from their model,
        widened by ``pixel_error``, are rejected.
    pixel_error : float
        Uncertainty of the measured blob and face edges, pixels.
    skin_threshold : float
        Skin probability above which a pixel is skin.
    depth_tolerance : float
        Relative disparity around a blob's median within which its pixels count.
    reinit_after : int
        Consecutive misses after which the colour model is dropped and the face
        detector runs again (0: never).
    haar_upscale : float
        The image is enlarged by this factor for the face detector, whose 24 px
        window is larger than a face 2 m away in a 320x240 image.
    haar_min_neighbours : int
        ``minNeighbors`` of ``detectMultiScale``.
    hair_share : float
        Share of the head box height above the top of the skin blob (hair, scalp).
    cascade_path : str, optional
        Viola-Jones cascade file; default OpenCV's ``haarcascade_frontalface_default.xml``.
    """

    name = "skin"

    def __init__(self, rig: StereoRig, *, size_model: HeadSizeModel = HeadSizeModel(), adaptation: float = 0.1,
                 blob_model: HeadSizeModel = FACE_BLOB_MODEL, face_model: HeadSizeModel = HAAR_FACE_MODEL,
                 max_size_sigma: float = 3.0, pixel_error: float = 2.0, skin_threshold: float = 0.7,
                 depth_tolerance: float = 0.1, reinit_after: int = 5, haar_upscale: float = 2.0,
                 haar_min_neighbours: int = 3, hair_share: float = 0.06, cascade_path: str | None = None):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        for name, model in (("size_model", size_model), ("blob_model", blob_model), ("face_model", face_model)):
            if not isinstance(model, HeadSizeModel):
                raise ValueError(f"{name} must be a HeadSizeModel, not {type(model).__name__}")
        for name, value in (("adaptation", adaptation), ("skin_threshold", skin_threshold),
                            ("hair_share", hair_share), ("depth_tolerance", depth_tolerance)):
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], not {value!r}")
        if not (max_size_sigma > 0):
            raise ValueError(f"max_size_sigma must be positive, not {max_size_sigma!r}")
        if not (pixel_error >= 0):
            raise ValueError(f"pixel_error must be >= 0, not {pixel_error!r}")
        if reinit_after < 0:
            raise ValueError(f"reinit_after must be >= 0, not {reinit_after!r}")
        if not (haar_upscale >= 1.0):
            raise ValueError(f"haar_upscale must be at least 1, not {haar_upscale!r}")
        if haar_min_neighbours < 0:
            raise ValueError(f"haar_min_neighbours must be >= 0, not {haar_min_neighbours!r}")
        self.rig = rig
        self.size_model = size_model
        self.adaptation = float(adaptation)
        self.blob_model = blob_model
        self.face_model = face_model
        self.max_size_sigma = float(max_size_sigma)
        self.pixel_error = float(pixel_error)
        self.skin_threshold = float(skin_threshold)
        self.depth_tolerance = float(depth_tolerance)
        self.reinit_after = int(reinit_after)
        self.haar_upscale = float(haar_upscale)
        self.haar_min_neighbours = int(haar_min_neighbours)
        self.hair_share = float(hair_share)
        path = cascade_path or cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
        self._cascade = cv2.CascadeClassifier(path)
        if self._cascade.empty():
            raise ValueError(f"cannot load the Viola-Jones face cascade {path!r}")
        #: The adapted colour model; None until a frontal face initialised it.
        self.model: SkinColourModel | None = None
        #: Consecutive frames without a head since the last detection.
        self.misses = 0

    def reset(self) -> None:
        """Forget the colour model (new sequence or new person)."""
        self.model = None
        self.misses = 0

    def find_face(self, left_rgb: np.ndarray, dmap: DisparityMap) -> np.ndarray | None:
        """The Viola-Jones frontal face ``x0, y0, x1, y1`` whose real size fits best, or None.

        The face's depth is the median disparity of the central half of its box.
        """
        check_inputs(left_rgb, dmap, self.rig, need_colour=True)
        gray = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
        s = self.haar_upscale
        if s != 1.0:
            gray = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)
        faces = self._cascade.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=self.haar_min_neighbours,
                                               minSize=(24, 24))
        best, best_sigma = None, self.max_size_sigma
        for fx, fy, fw, fh in np.asarray(faces, dtype=np.float64).reshape(-1, 4) / s:
            box = clip_box(fx, fy, fx + fw, fy + fh, self.rig.width, self.rig.height)
            z = self.rig.disparity_to_depth(central_disparity(dmap, box)[0])
            if not math.isfinite(z):
                continue
            model = self.face_model.with_pixel_error(z, self.rig, self.pixel_error)
            sigma = model.distance(fw * z / self.rig.fx, fh * z / self.rig.fy)
            if sigma <= best_sigma:
                best, best_sigma = box, sigma
        return best

    def blobs(self, left_rgb: np.ndarray, dmap: DisparityMap, model: SkinColourModel | None = None) -> list[SkinBlob]:
        """Skin blobs of the frame under ``model`` (default: the detector's), largest first.

        Each blob is cut to its pixels within ``depth_tolerance`` of its median
        disparity (skin-coloured things at other depths are not the face), and
        measured there; blobs with too little disparity are dropped.
        """
        model = self.model if model is None else model
        if model is None:
            raise ValueError("no skin colour model yet: initialise one (find_face, SkinColourModel.from_face)")
        probability = model.probability(left_rgb)
        skin = cv2.compare(probability, self.skin_threshold, cv2.CMP_GT)
        # Morphological filtering: opening drops isolated skin-coloured pixels,
        # closing joins the face across eyes, brows and mouth.
        skin = cv2.morphologyEx(skin, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        skin = cv2.morphologyEx(skin, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(skin, connectivity=8)
        rig = self.rig
        found = []
        for label in 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA], kind="stable"):
            x, y, w, h, area = (int(v) for v in stats[label])
            if area < 12:
                break
            rows, cols = np.nonzero(labels[y:y + h, x:x + w] == label)
            d = dmap.disparity[y:y + h, x:x + w][rows, cols]
            has = d > 0  # NaN compares False
            if has.sum() < max(6, 0.2 * area):
                continue
            d_med = median(d[has])
            keep = has & (np.abs(d - d_med) <= self.depth_tolerance * d_med)
            rows, cols = rows[keep], cols[keep]
            if rows.size < 6:
                continue
            z = rig.disparity_to_depth(d_med)
            box = np.array([x + cols.min(), y + rows.min(), x + cols.max() + 1, y + rows.max() + 1], np.int32)
            width_m, height_m = (box[2] - box[0]) * z / rig.fx, (box[3] - box[1]) * z / rig.fy
            blob_model = self.blob_model.with_pixel_error(z, rig, self.pixel_error)
            found.append(SkinBlob(box, z, blob_model.log_likelihood(width_m, height_m),
                                  blob_model.distance(width_m, height_m),
                                  float(probability[y + rows, x + cols].mean()),
                                  np.stack([y + rows, x + cols], axis=1)))
        return found

    def head_box(self, blob: SkinBlob) -> np.ndarray:
        """The head box the face blob implies.

        The model's mean head size at the blob's depth, centred on the blob horizontally, its
        top ``hair_share`` of a head above the blob's top.
        """
        head_w, head_h = self.size_model.expected_pixels(blob.depth, self.rig)
        cx = (blob.box[0] + blob.box[2]) / 2.0
        y0 = blob.box[1] - self.hair_share * head_h
        return clip_box(cx - head_w / 2, y0, cx + head_w / 2, y0 + head_h, self.rig.width, self.rig.height)

    def detect(self, left_rgb: np.ndarray, dmap: DisparityMap) -> HeadDetection:
        """Find the head in one frame; initialises (Viola-Jones) and adapts the colour model.

        Parameters
        ----------
        left_rgb : (H, W, 3) uint8
            Left image, RGB.
        dmap : DisparityMap
            Disparity of the pair in the left image (gives each blob's depth).

        Returns
        -------
        HeadDetection
            ``found=False`` while no face has initialised the colour model, or when
            no skin blob has a plausible real-world size.
        """
        check_inputs(left_rgb, dmap, self.rig, need_colour=True)
        face = None
        if self.model is None:
            face = self.find_face(left_rgb, dmap)
            if face is None:
                return HeadDetection.none(self.name)
            self.model = SkinColourModel.from_face(left_rgb, face)
        result = self._detect_with_model(left_rgb, dmap, face)
        if result.found:
            self.misses = 0
            background = np.ones(result.mask.shape, bool)
            x0, y0, x1, y1 = result.box
            background[y0:y1, x0:x1] = False
            self.model = self.model.updated(left_rgb, result.mask, self.adaptation, background)
        else:
            self.misses += 1
            if face is not None or (self.reinit_after and self.misses >= self.reinit_after):
                self.reset()  # a model whose own face yields no blob is not worth keeping
        return result

    def _detect_with_model(self, left_rgb: np.ndarray, dmap: DisparityMap, face: np.ndarray | None) -> HeadDetection:
        """The head from the most plausible skin blob (on the initialising frame: one on the face)."""
        blobs = [b for b in self.blobs(left_rgb, dmap) if b.size_sigma <= self.max_size_sigma]
        if face is not None:
            blobs = [b for b in blobs if box_iou(b.box, face) > 0.0]
        if not blobs:
            return HeadDetection.none(self.name)
        # The most face-sized blob, trusting the surer skin colour more.
        best = max(blobs, key=lambda b: b.log_likelihood + math.log(max(b.probability, 1e-6)))
        mask = np.zeros(dmap.disparity.shape, bool)
        mask[best.pixels[:, 0], best.pixels[:, 1]] = True
        return HeadDetection(True, self.head_box(best), mask, float(best.depth), float(best.log_likelihood),
                             self.name)
