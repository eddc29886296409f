"""The synthetic stereo scene of the front end's tests, rendered with numpy.

A textured, skin-coloured, head-sized ellipsoid 1 m in front of the left camera, on
a neck and a torso box, in front of a textured wall 3 m away. Both cameras are
ray-cast from the same world, so the pair has a true disparity and goes through the
real matcher (stereohead.frontend.stereo.compute_disparity).
"""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.frontend.detect.base import HeadSizeModel
from stereohead.frontend.stereo import compute_disparity
from stereohead.rig import StereoRig

RIG = StereoRig.from_lens()
MODEL = HeadSizeModel()
HEAD_CENTRE = np.array([0.0, -0.05, 1.0])
WALL_Z = 3.0

SKIN_RGB = np.array([205.0, 140.0, 110.0])
WALL_RGB = np.array([95.0, 115.0, 150.0])
TORSO_RGB = np.array([60.0, 90.0, 70.0])


def _noise(u: np.ndarray, v: np.ndarray, cell: float, seed: int) -> np.ndarray:
    """Bilinear value noise in [-1, 1] over surface coordinates (metres), ``cell`` metres per knot."""
    grid = np.random.default_rng(seed).uniform(-1.0, 1.0, (512, 512))
    gu, gv = u / cell + 256.0, v / cell + 256.0
    i, j = np.floor(gu).astype(int) % 511, np.floor(gv).astype(int) % 511
    fu, fv = gu - np.floor(gu), gv - np.floor(gv)
    return ((1 - fu) * (1 - fv) * grid[i, j] + fu * (1 - fv) * grid[i + 1, j]
            + (1 - fu) * fv * grid[i, j + 1] + fu * fv * grid[i + 1, j + 1])


def _render(camera_x: float, head_scale: float, centre: np.ndarray = HEAD_CENTRE,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGB image, depth and head mask seen by a camera at (camera_x, 0, 0) looking along +z.

    The head is centred at ``centre`` (metres, left-camera frame), neck and torso below it.
    """
    v, u = np.mgrid[0:RIG.height, 0:RIG.width].astype(np.float64)
    dx, dy = (u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy  # ray (dx, dy, 1) per unit depth
    depth = np.full(u.shape, WALL_Z)
    surface = np.zeros(u.shape, int)  # 0 wall, 1 head, 2 neck / torso
    # Head: ellipsoid of the size model's mean box (width x height), 0.2 m deep.
    semi = np.array([MODEL.width_mean / 2, MODEL.height_mean / 2, 0.10]) * head_scale
    # Ray origin (camera_x, 0, 0) relative to the centre, in units of the semi-axes.
    ox = (camera_x - centre[0]) / semi[0]
    oy = -centre[1] / semi[1]
    oz = -centre[2] / semi[2]
    a = (dx / semi[0]) ** 2 + (dy / semi[1]) ** 2 + (1.0 / semi[2]) ** 2
    b = 2 * (ox * dx / semi[0] + oy * dy / semi[1] + oz / semi[2])
    c = ox ** 2 + oy ** 2 + oz ** 2 - 1.0
    disc = b * b - 4 * a * c
    t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    hit = (t > 0) & (t < depth)
    depth[hit], surface[hit] = t[hit], 1
    # Neck and torso: planes facing the camera (x, y ranges in metres, at depth z).
    head_bottom = centre[1] + semi[1]
    behind = centre[2] - HEAD_CENTRE[2]
    for x0, x1, y0, y1, z in ((-0.05, 0.05, head_bottom - 0.03, head_bottom + 0.06, 1.04 + behind),
                              (-0.20, 0.20, head_bottom + 0.05, 2.0, 1.06 + behind)):
        x0, x1 = x0 + centre[0], x1 + centre[0]
        x, y = camera_x + dx * z, dy * z
        hit = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1) & (z < depth)
        depth[hit], surface[hit] = z, 2
    # Texture in world coordinates, so both cameras see the same surface pattern.
    wx, wy = camera_x + dx * depth, dy * depth
    shade = np.where(surface == 0, _noise(wx, wy, 0.02, 1), np.where(surface == 1, _noise(wx, wy, 0.012, 2),
                                                                      _noise(wx, wy, 0.012, 3)))
    base = np.where((surface == 0)[..., None], WALL_RGB, np.where((surface == 1)[..., None], SKIN_RGB, TORSO_RGB))
    image = np.clip(base * (1.0 + 0.35 * shade[..., None]), 0, 255).astype(np.uint8)
    return image, depth, surface == 1


def _scene(head_scale: float = 1.0, centre: np.ndarray = HEAD_CENTRE, **stereo) -> dict:
    left, depth, mask = _render(0.0, head_scale, centre)
    right, _, _ = _render(RIG.baseline, head_scale, centre)
    rows, cols = np.nonzero(mask)
    box = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], np.int32)
    return {"left": left, "right": right, "depth": depth, "mask": mask, "box": box,
            "head_depth": float(np.median(depth[mask])), "dmap": compute_disparity(left, right, **stereo)}


@pytest.fixture(scope="session")
def head_scene():
    """``head_scene(head_scale=1.0, centre=(0, -0.05, 1.0), **stereo)``: the pair, its truth and its disparity.

    A dict: ``left``, ``right`` (RGB uint8), ``depth``, ``mask`` and ``box`` of the head,
    ``head_depth`` (its median depth, m), ``dmap`` (compute_disparity with ``stereo``);
    for :data:`RIG`, ``StereoRig.from_lens()``.
    """
    return _scene


@pytest.fixture(scope="module")
def scene() -> dict:
    return _scene()
