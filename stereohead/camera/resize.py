"""A rectified rig at another working size: crop, then scale (``stereohead rig resize``, ``stereohead resize``).

A large rectified pair (a 2048x1024 rectification of converging 1024x1024 cameras,
say) is more pixels than a head needs and has black margins: the model's working
resolution is a crop of it, scaled down. :class:`PairResize` is that crop and scale;
:func:`resize_rig` gives the rig of the images it makes (the same cameras: the
principal point moves with the crop, the focal length scales, the baseline stays), and
:func:`resize_folder` turns folders of rectified pairs into pairs of the small rig.
A rig file written by ``stereohead rig resize`` records the resize, so that the pairs
of the large rig can be brought to it later without repeating the figures.

Pixel convention (OpenCV's, as :class:`~stereohead.rig.StereoRig`): pixel centres lie at
integer coordinates, so scaling by ``s`` maps ``x`` to ``(x + 0.5) s - 0.5``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereohead.errors import UserError
from stereohead.frontend.stereo import blank_regions
from stereohead.rig import StereoRig

__all__ = ["PairResize", "resize_rig", "trim_black", "resize_folder", "load_resize"]


@dataclass(frozen=True)
class PairResize:
    """Crop ``(x0, y0, x1, y1)`` (exclusive ends) of a ``source_size`` image, then scale it by ``scale``.

    One scale for both axes, so that square pixels stay square (renders need them).

    Parameters
    ----------
    source_size : (width, height)
        The images the crop applies to, pixels.
    crop : (x0, y0, x1, y1)
        The kept part, pixels of the source.
    scale : float
        Size of the result over the size of the crop; the result is ``round(crop * scale)`` pixels.
    """

    source_size: tuple[int, int]
    crop: tuple[int, int, int, int]
    scale: float

    def __post_init__(self) -> None:
        w, h = (int(v) for v in self.source_size)
        x0, y0, x1, y1 = (int(v) for v in self.crop)
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise UserError(f"crop {x0},{y0},{x1},{y1} does not lie inside the {w}x{h} image")
        if not (0 < float(self.scale) <= 4):
            raise UserError(f"scale must be in (0, 4], got {self.scale}")
        object.__setattr__(self, "source_size", (w, h))
        object.__setattr__(self, "crop", (x0, y0, x1, y1))
        object.__setattr__(self, "scale", float(self.scale))
        if min(self.size) < 16:
            raise UserError(f"resized images of {self.size[0]}x{self.size[1]} px are too small (16 px at least)")

    @property
    def size(self) -> tuple[int, int]:
        """Width and height of the result, pixels (OpenCV's rounding)."""
        x0, y0, x1, y1 = self.crop
        return int(round((x1 - x0) * self.scale)), int(round((y1 - y0) * self.scale))

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The cropped and scaled image (area averaging when shrinking, as a camera's binning)."""
        if image.shape[1::-1] != self.source_size:
            raise UserError(f"image is {image.shape[1]}x{image.shape[0]}; this resize takes "
                             f"{self.source_size[0]}x{self.source_size[1]} images")
        x0, y0, x1, y1 = self.crop
        part = image[y0:y1, x0:x1]
        # No output size: OpenCV then scales by exactly fx = fy (a size would set each axis's own).
        out = cv2.resize(part, None, fx=self.scale, fy=self.scale,
                         interpolation=cv2.INTER_AREA if self.scale <= 1 else cv2.INTER_LINEAR)
        assert out.shape[1::-1] == self.size
        return out

    def to_dict(self) -> dict:
        """JSON-able form (a rig file's ``resize`` entry)."""
        return {"source_size": list(self.source_size), "crop": list(self.crop), "scale": self.scale,
                "size": list(self.size)}

    @classmethod
    def from_dict(cls, d: dict) -> "PairResize":
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(tuple(d["source_size"]), tuple(d["crop"]), float(d["scale"]))
        except (KeyError, TypeError) as exc:
            raise UserError(f"a resize entry needs source_size, crop and scale ({exc})") from None


def load_resize(path: str | Path) -> "PairResize | None":
    """The resize a rig file records (``stereohead rig resize``); None for a rig that is not resized."""
    from stereohead.camera.rigfile import read_rig_document

    doc, path = read_rig_document(path)
    if doc.get("resize") is None:
        return None
    try:
        return PairResize.from_dict(doc["resize"])
    except ValueError as exc:
        raise UserError(f"rig file {path}: {exc}") from None


def resize_rig(rig: StereoRig, scale: float | None = None, crop: tuple[int, int, int, int] | None = None,
               width: int | None = None) -> tuple[StereoRig, PairResize]:
    """The rig of ``rig``'s images cropped to ``crop`` and scaled by ``scale`` (or to ``width`` pixels).

    Returns the new rig and the :class:`PairResize` that makes its images.
    """
    if (scale is None) == (width is None):
        raise UserError("give a scale or a width, one of them")
    crop = crop if crop is not None else (0, 0, rig.width, rig.height)
    x0, y0, x1, y1 = (int(v) for v in crop)
    cw = x1 - x0
    s = scale if scale is not None else width / cw
    resize = PairResize((rig.width, rig.height), (x0, y0, x1, y1), s)
    size = resize.size
    small = StereoRig(size[0], size[1], rig.fx * s, rig.fy * s, (rig.cx - x0 + 0.5) * s - 0.5,
                      (rig.cy - y0 + 0.5) * s - 0.5, rig.baseline, rig.orientation)
    return small, resize


def trim_black(left: np.ndarray, right: np.ndarray) -> tuple[int, int, int, int]:
    """The crop that drops the all-black rows and columns along the borders of a rectified pair.

    The box of every pixel that is not blank (:func:`~stereohead.frontend.stereo.blank_regions`,
    before its widening) in either image.
    """
    keep = np.zeros(left.shape[:2], bool)
    for image in (left, right):
        gray = image if image.ndim == 2 else image.max(axis=2)
        blank = blank_regions(gray, block_size=0)
        keep |= ~blank if blank is not None else np.ones(gray.shape, bool)
    rows, cols = np.flatnonzero(keep.any(1)), np.flatnonzero(keep.any(0))
    if rows.size == 0:
        raise UserError("the images are black")
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def resize_folder(resize: PairResize, rig: StereoRig, left, right, out_dir: str | Path,
                  progress: bool = False) -> dict:
    """Crop and scale every rectified pair matching ``left`` / ``right`` into ``out_dir``.

    Writes ``out_dir/left/STEM.png``, ``out_dir/right/STEM.png`` and ``out_dir/rig.json`` (``rig``,
    the resized one), the layout ``stereohead rectify`` writes.

    Returns
    -------
    dict
        ``{"written": pairs, "unpaired": images without a partner}``.
    """
    from stereohead.camera.rectify import map_pair_folder

    return map_pair_folder(lambda a, b: (resize.apply(a), resize.apply(b)), left, right, out_dir, rig, "resize",
                           progress)
