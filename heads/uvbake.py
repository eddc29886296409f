"""Rasterise a mesh into its UV layout so 3D quantities can be baked into textures.

A :class:`TexelMap` records, for every texel whose centre lies inside a UV
triangle, that triangle and the barycentric coordinates of the texel centre.
Any per-vertex quantity (3D position, region masks) then interpolates to the
texels; texels outside all triangles copy their nearest covered texel so that
bilinear texture filtering does not pull in black across UV seams.

Texel convention (Mitsuba's, for textures handed to a ``bitmap``): image row
``r`` holds v = 1 - (r + 0.5) / H, column ``c`` holds u = (c + 0.5) / W.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class TexelMap:
    """Texel-to-surface lookup of one UV layout at one resolution.

    Attributes
    ----------
    shape : (H, W)
    rows, cols : (K,) int64
        Covered texels.
    tri : (K,) int64
        Triangle under each covered texel.
    bary : (K, 3) float32
        Barycentric coordinates of the texel centre in that triangle.
    fill : (H*W,) int64
        For every texel (row-major), the index (0..K-1) of the covered texel whose
        value it takes: itself where covered, the nearest covered one elsewhere.
    """

    shape: tuple
    rows: np.ndarray
    cols: np.ndarray
    tri: np.ndarray
    bary: np.ndarray
    fill: np.ndarray

    def interpolate(self, faces: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Interpolate per-vertex ``values`` (N, ...) to the covered texels (K, ...)."""
        corner = values[faces[self.tri]]  # (K, 3, ...)
        b = self.bary.reshape(self.bary.shape + (1,) * (corner.ndim - 2))
        return (corner * b).sum(axis=1)

    def to_image(self, texel_values: np.ndarray) -> np.ndarray:
        """Scatter covered-texel values (K, C) into a full (H, W, C) image, filling the rest."""
        h, w = self.shape
        vals = np.asarray(texel_values)
        return vals[self.fill].reshape((h, w) + vals.shape[1:])


def build_texel_map(uv: np.ndarray, faces: np.ndarray, shape: tuple) -> TexelMap:
    """Rasterise ``faces`` at their ``uv`` into an image of ``shape`` (H, W).

    Parameters
    ----------
    uv : (N, 2) array
        Texture coordinates, v = 0 at the bottom row.
    faces : (M, 3) int array
    shape : (H, W)
    """
    h, w = shape
    # Texel-space coordinates of the vertices (x = column, y = row), centre convention.
    px = np.column_stack([uv[:, 0] * w - 0.5, (1.0 - uv[:, 1]) * h - 0.5])
    ids = np.full((h, w), -1, dtype=np.int32)
    # cv2 rasterises integer polygons; 8 bits of sub-pixel precision via `shift`.
    shift = 8
    pts = np.round(px[faces] * (1 << shift)).astype(np.int32)
    area = _signed_area(px[faces])
    for k in np.argsort(np.abs(area)):  # small triangles last so slivers survive
        cv2.fillConvexPoly(ids, pts[k], int(k), lineType=cv2.LINE_8, shift=shift)
    rows, cols = np.nonzero(ids >= 0)
    tri = ids[rows, cols].astype(np.int64)
    bary = _barycentric(px[faces[tri]], np.column_stack([cols, rows]).astype(np.float64))
    covered = np.zeros((h, w), dtype=bool)
    covered[rows, cols] = True
    order = np.full((h, w), -1, dtype=np.int64)
    order[rows, cols] = np.arange(len(rows))
    _, (ri, ci) = ndimage.distance_transform_edt(~covered, return_indices=True)
    fill = order[ri, ci].ravel()
    return TexelMap(shape=(h, w), rows=rows, cols=cols, tri=tri, bary=bary.astype(np.float32), fill=fill)


def _signed_area(tri_px: np.ndarray) -> np.ndarray:
    a, b, c = tri_px[:, 0], tri_px[:, 1], tri_px[:, 2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))


def _barycentric(tri_px: np.ndarray, p: np.ndarray) -> np.ndarray:
    # Clipped to the triangle: cv2 also fills texels whose centre is just outside.
    a, b, c = tri_px[:, 0], tri_px[:, 1], tri_px[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = (v0 * v0).sum(1)
    d01 = (v0 * v1).sum(1)
    d11 = (v1 * v1).sum(1)
    d20 = (v2 * v0).sum(1)
    d21 = (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) < 1e-12, 1e-12, den)
    l1 = (d11 * d20 - d01 * d21) / den
    l2 = (d00 * d21 - d01 * d20) / den
    bary = np.clip(np.column_stack([1 - l1 - l2, l1, l2]), 0.0, 1.0)
    return bary / bary.sum(axis=1, keepdims=True)
